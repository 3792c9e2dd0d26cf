"""Checks shared by the CLI tests: the contract for bad input."""


def assert_usage_error(status: int, out: str, err: str, names: str) -> None:
    """Exit status 2, nothing on stdout, exactly one ``raytrace: error: ...`` line on stderr
    that contains ``names``, and no traceback."""
    assert status == 2, err
    assert out == ""
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("raytrace: error: "), err
    assert names in lines[0]
    assert "Traceback" not in err
