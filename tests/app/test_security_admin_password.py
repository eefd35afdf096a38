"""``dualguide admin create`` takes the password from a prompt or standard input
(``--password-stdin``), not the command line; ``--password`` still works, with a warning.
Each way, the experimenter can then log in to a real server.
"""

from __future__ import annotations

from experimenter_login import logged_in


def test_password_from_stdin_prompt_or_flag(tmp_path, live_server, run_cli) -> None:
    data = tmp_path / "data"
    base = ["admin", "create", "--data-dir", str(data)]
    res = run_cli(*base, "--username", "stdin", "--password-stdin", input_text="from-stdin-1\n")
    assert res.returncode == 0, res.stderr
    assert "WARNING" not in res.stderr and "from-stdin-1" not in res.stdout + res.stderr
    # no option: a prompt (asked twice; here answered on standard input)
    res = run_cli(*base, "--username", "prompted", input_text="from-prompt-1\nfrom-prompt-1\n")
    assert res.returncode == 0, res.stderr
    assert "from-prompt-1" not in res.stdout
    res = run_cli(*base, "--username", "mismatch", input_text="one-password\nanother-one\n")
    assert res.returncode != 0
    res = run_cli(*base, "--username", "flag", "--password", "from-flag-12")
    assert res.returncode == 0 and "WARNING" in res.stderr and "--password-stdin" in res.stderr
    res = run_cli(*base, "--username", "short", "--password-stdin", input_text="short\n")
    assert res.returncode == 2 and "at least 8 characters" in res.stderr
    res = run_cli(*base, "--username", "x", "--password-stdin", "--password", "abcdefghi")
    assert res.returncode == 2

    server = live_server(data)
    for user, password in (
        ("stdin", "from-stdin-1"),
        ("prompted", "from-prompt-1"),
        ("flag", "from-flag-12"),
    ):
        with logged_in(server.url, user, password) as client:
            assert client.get("/admin").status_code == 200
