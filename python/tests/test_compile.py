"""`derl.compile` and `derl.check`: the same diagnostics as `derlc check`."""

from __future__ import annotations

import json
import pickle
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

import derl
import derl.trl


def derlc_check_json(derlc: Path, path: Path, *flags: str) -> dict[str, object]:
    out = subprocess.run(
        [str(derlc), "check", "--format", "json", *flags, str(path)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert out.returncode in (0, 1), out.stderr
    lines = out.stdout.splitlines()
    assert len(lines) == 1, out.stdout
    report: dict[str, object] = json.loads(lines[0])
    return report


def corpus(root: Path) -> list[Path]:
    files = sorted((root / "tests" / "corpus" / "errors").glob("*.drl"))
    files += sorted((root / "examples").glob("*/*.drl"))
    assert len(files) > 30
    return files


def test_check_equals_derlc_check_json_on_every_corpus_file(root: Path, derlc: Path) -> None:
    seen_errors = 0
    for path in corpus(root):
        for flags in ([], ["--domain", "paper_math"]):
            expected = derlc_check_json(derlc, path, *flags)
            domain = flags[1] if flags else None
            got = derl.check(path, domain=domain).to_dict()
            assert got == expected, path
            seen_errors += not got["ok"]
    assert seen_errors > 30


def test_lint_levels_are_those_of_derlc(root: Path, derlc: Path) -> None:
    hack = root / "examples" / "household" / "hack.drl"
    for deny, allow in [(["warnings"], []), ([], ["hackable"]), (["hackable"], ["hackable"])]:
        flags = [f for d in deny for f in ("--deny", d)] + [
            f for a in allow for f in ("--allow", a)
        ]
        expected = derlc_check_json(derlc, hack, *flags)
        assert derl.check(hack, deny=deny, allow=allow).to_dict() == expected


def test_compile_gives_range_canonical_form_and_warnings(root: Path) -> None:
    r = derl.compile("0.4 * g1 + 0.6 * g2", domain="paper_math")
    assert r.range is not None
    lo, hi = r.range
    assert lo <= 0.4 * 1e-6 + 0.6 * 1e-6 and hi >= 1.0
    assert r.primitives == ["g1", "g2", "g3", "g4"] and r.signals == []
    assert r.reads == ["g1", "g2"]
    assert r.bounds["g1"] == (1e-6, 1 + 1e-6)
    # The same function written differently has the same canonical form.
    same = derl.compile("let a = 0.4 * g1;\nreward a + 0.6 * g2;", domain="paper_math")
    assert same.canonical == r.canonical
    assert derl.compile("0.6 * g2 + 0.4 * g1", domain="paper_math").canonical != r.canonical
    assert derl.compile("0.4*g1+0.6*(g2)", domain="paper_math").formatted.strip() == (
        "0.4 * g1 + 0.6 * g2"
    )
    hack = derl.compile((root / "examples/household/hack.drl").read_text(), name="hack.drl")
    codes = [d.code for d in hack.diagnostics]
    assert "hackable" in codes
    d = hack.diagnostics[codes.index("hackable")]
    assert d.severity == "warning" and d.file == "hack.drl" and d.line == 5
    assert "hackable" in d.rendered and d.rendered == str(d)
    assert hack.horizon == 50


def test_a_formula_with_errors_raises_with_the_rendered_diagnostics() -> None:
    with pytest.raises(derl.CompileError) as e:
        derl.compile("g1 + gg2 / 0", domain="paper_math", name="bad.drl")
    message = str(e.value)
    assert "unknown-name" in message and "did you mean `g2`?" in message
    assert "bad.drl:1:6" in message
    [d] = [d for d in e.value.diagnostics if d.code == "unknown-name"]
    assert (d.line, d.column, d.end_line, d.end_column) == (1, 6, 1, 9)
    assert isinstance(e.value, ValueError) and isinstance(e.value, derl.DerlError)
    with pytest.raises(derl.CompileError, match="no domain named `nope`"):
        derl.compile("x", domain="nope")
    with pytest.raises(derl.CompileError, match="has no `reward`"):
        derl.compile("primitive x: [0, 1];")
    with pytest.raises(derl.CompileError, match="hackable"):
        derl.compile(
            "use household;\nreward 0.1 * success + 0.9 * mean(moved, all);", deny=["warnings"]
        )


def test_stdlib_directories_are_searched_first(tmp_path: Path) -> None:
    (tmp_path / "mine.drl").write_text("primitive speed: [0, 10];\n")
    r = derl.compile("speed / 10", domain="mine", stdlib=tmp_path)
    assert r.range == (0.0, 1.0)
    assert derl.compile("speed / 10", domain="mine", stdlib=[str(tmp_path)]).range == (0.0, 1.0)
    np.testing.assert_array_equal(r.score({"speed": np.array([5.0])}), [0.5])


def test_check_raises_only_for_unreadable_files(tmp_path: Path) -> None:
    with pytest.raises(derl.FileError, match="missing.drl") as missing:
        derl.check(tmp_path / "missing.drl")
    assert isinstance(missing.value, OSError) and missing.value.line is None
    bad = tmp_path / "latin1.drl"
    bad.write_bytes("use paper_math;\nreward g1 + \u00e9".encode("utf-8")[:-2] + b"\xe9 g2;\n")
    with pytest.raises(derl.FileError, match=r"latin1\.drl:2:13: not UTF-8 text \(byte 0xe9") as e:
        derl.check(bad)
    assert (e.value.path, e.value.line, e.value.column) == (str(bad), 2, 13)
    assert isinstance(e.value, OSError) and isinstance(e.value, derl.DerlError)
    # A byte-order mark is skipped, but counts in the offset into the file.
    bom = tmp_path / "bom.drl"
    bom.write_bytes(b"\xef\xbb\xbfab\xff")
    with pytest.raises(derl.FileError, match=r"bom\.drl:1:3: .*byte 0xff at offset 5\)"):
        derl.check(bom)
    # A formula given as a path is read the same way by the trainer adapters.
    with pytest.raises(derl.FileError, match=":2:13: not UTF-8"):
        derl.trl.reward_function(bad, primitives={})


# Each is refused by `derlc check` with exit code 2, and by derl.compile and
# derl.check with derl.UsageError.
BAD_LINTS = [
    (["vetoo"], [], "deny: unknown lint `vetoo`; did you mean `veto`?"),
    ([], ["bogus"], "allow: unknown lint `bogus`; the lints are"),
    (["unknown-name"], [], "is an error, not a lint"),
]


@pytest.mark.parametrize(("deny", "allow", "message"), BAD_LINTS)
def test_unknown_lint_codes_are_refused_as_derlc_refuses_them(
    root: Path, derlc: Path, deny: list[str], allow: list[str], message: str
) -> None:
    path = root / "examples" / "paper_math" / "weighted.drl"
    flags = [f for c in deny for f in ("--deny", c)] + [f for c in allow for f in ("--allow", c)]
    cli = subprocess.run([str(derlc), "check", *flags, str(path)], capture_output=True, text=True)
    assert cli.returncode == 2, cli.stderr
    with pytest.raises(derl.UsageError, match=re.escape(message)):
        derl.compile("0.5 * g1 + 0.5 * g2", domain="paper_math", deny=deny, allow=allow)
    with pytest.raises(derl.UsageError, match=re.escape(message)):
        derl.check(path, deny=deny, allow=allow)


def test_lint_codes_are_read_as_derlc_reads_them() -> None:
    source = "use household;\nreward 0.1 * success + 0.9 * mean(moved, all);"
    assert {d.code for d in derl.compile(source).diagnostics} == {"hackable"}
    with pytest.raises(derl.CompileError, match="hackable"):
        derl.compile(source, deny=["warning[HACKABLE]"])
    # allow=["warnings"] silences every lint, as `derlc --allow warnings` does.
    assert derl.compile(source, allow=["warnings"]).diagnostics == []


def test_a_stdlib_that_is_not_a_directory_is_refused(
    root: Path, derlc: Path, tmp_path: Path
) -> None:
    file = tmp_path / "mine.drl"
    file.write_text("primitive speed: [0, 10];\n")
    path = root / "examples" / "paper_math" / "weighted.drl"
    for stdlib, message in [
        (file, "mine.drl: not a directory"),
        (tmp_path / "nowhere", "nowhere: No such file or directory"),
    ]:
        cli = subprocess.run(
            [str(derlc), "check", "--stdlib", str(stdlib), str(path)], capture_output=True
        )
        assert cli.returncode == 2, cli.stderr
        with pytest.raises(derl.UsageError, match=f"stdlib=.*{message}"):
            derl.compile("speed / 10", domain="mine", stdlib=stdlib)
        with pytest.raises(derl.UsageError, match=f"stdlib=.*{message}"):
            derl.check(path, stdlib=[tmp_path, stdlib])


def test_rewards_pickle_by_recompiling(tmp_path: Path) -> None:
    (tmp_path / "mine.drl").write_text("primitive speed: [0, 10];\n")
    r = derl.compile("speed / 10", domain="mine", stdlib=tmp_path, allow=["constant"], name="s")
    back = pickle.loads(pickle.dumps(r))
    assert back.canonical == r.canonical and back.name == "s"
    x = {"speed": np.linspace(0, 10, 7)}
    np.testing.assert_array_equal(back.score(x), r.score(x))


UNPICKLE = """
import pickle, sys
r = pickle.loads(sys.stdin.buffer.read())
print(r.range, r.bounds, [d.file for d in r.diagnostics])
"""


def test_a_pickle_holds_the_domain_text_not_the_stdlib_path(tmp_path: Path) -> None:
    stdlib = tmp_path / "only-here"
    stdlib.mkdir()
    (stdlib / "mine.drl").write_text("primitive speed: [0, 10];\nprimitive unused: [2, 3];\n")
    r = derl.compile("use mine;\nreward speed / 10;", stdlib=stdlib, name="s")
    assert [d.code for d in r.diagnostics] == []
    data = pickle.dumps(r)
    # The directory is gone, as it would be on a Ray worker that never had it.
    shutil.rmtree(stdlib)
    back = pickle.loads(data)
    assert (back.range, back.bounds) == ((0.0, 1.0), {"speed": (0.0, 10.0), "unused": (2.0, 3.0)})
    assert pickle.loads(pickle.dumps(back)).bounds == back.bounds
    # And in another process, whose working directory is elsewhere.
    out = subprocess.run(
        [sys.executable, "-c", UNPICKLE],
        input=data,
        capture_output=True,
        cwd=tmp_path,
        check=True,
    )
    assert out.stdout.decode().split("{")[0].strip() == "(0.0, 1.0)"
    assert "'speed': (0.0, 10.0), 'unused': (2.0, 3.0)" in out.stdout.decode()


def test_unpickling_names_the_domain_file_as_before_and_leaves_no_files() -> None:
    # A pickle whose domain no longer compiles (say, from another derl
    # version): the error names the file the domain came from, not the
    # temporary directory it is rebuilt in, and that directory is removed.
    def leftovers() -> set[Path]:
        return set(Path(tempfile.gettempdir()).glob("derl-domains-*"))

    before = leftovers()
    broken = [("mine", "/home/me/stdlib/mine.drl", "primitive speed: [0, ;\n")]
    with pytest.raises(derl.CompileError, match="/home/me/stdlib/mine.drl") as e:
        derl._derl._rebuild("use mine;\nreward speed;", "s", None, [], [], broken)
    assert "derl-domains-" not in str(e.value)
    assert leftovers() == before
    with pytest.raises(RuntimeError, match="is not a domain name"):
        derl._derl._rebuild("0.5", "s", None, [], [], [("../x", "x", "")])
    assert leftovers() == before
