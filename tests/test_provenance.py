"""One provenance collector: versions from installed metadata, the git commit of this source tree only;
one metadata naming scheme (diffbot.*), with logs under the old names still read.

Cost: about 1 s (a few git calls and two tiny MCAP files).
"""

import ast
import subprocess
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest

from analytic import PAPER, Trajectory
from diffbot_mj import provenance
from diffbot_mj.mcaplog import read_run, write_run
from diffbot_mj.mcaplog import _records as records
from diffbot_mj.mcaplog._reader import check_file

ROOT = Path(__file__).resolve().parents[1]


def _git(cwd, *args):
    return subprocess.run(["git", "-C", str(cwd), *args], capture_output=True, text=True, check=True).stdout.strip()


def _repo(path: Path, files: dict[str, str]) -> str:
    path.mkdir(parents=True, exist_ok=True)
    _git(path, "init", "-q")
    for name, text in files.items():
        (path / name).parent.mkdir(parents=True, exist_ok=True)
        (path / name).write_text(text)
    _git(path, "add", ".")
    _git(path, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "x")
    return _git(path, "rev-parse", "HEAD")


def test_versions_come_from_installed_metadata():
    v = provenance.versions()
    assert v["diffbot-mj"] == metadata.version("diffbot-mj") and v["mujoco"] == metadata.version("mujoco-core")
    assert provenance.collect(("no-such-distribution-x",))["no-such-distribution-x"] == "not installed"
    assert "no-such-distribution-x" not in provenance.versions(("no-such-distribution-x",))


def test_the_commit_is_this_trees_own():
    if not (ROOT / ".git").exists():
        pytest.skip("the tests run from a source tree that is not a git checkout")
    head = _git(ROOT, "rev-parse", "HEAD")
    assert provenance.git_commit().removesuffix("-dirty") == head


def test_an_enclosing_repository_is_never_named(tmp_path):
    foreign = _repo(tmp_path / "user_project", {"README": "someone else's work\n",
                                                "venv/lib/site-packages/diffbot_mj/__init__.py": ""})
    site = tmp_path / "user_project" / "venv" / "lib" / "site-packages"
    assert _git(site, "rev-parse", "HEAD") == foreign          # what `git -C site-packages` would have said
    assert provenance.git_commit(site) is None
    # a repository at that very folder that does not track the package is foreign too
    other = tmp_path / "other"
    _repo(other, {"x.txt": "x"})
    (other / "diffbot_mj").mkdir()
    (other / "diffbot_mj" / "__init__.py").write_text("")
    assert provenance.git_commit(other) is None
    # a clone of the package is named, dirty when a tracked file changed
    clone = tmp_path / "clone"
    sha = _repo(clone, {"diffbot_mj/__init__.py": ""})
    assert provenance.git_commit(clone) == sha
    (clone / "diffbot_mj" / "__init__.py").write_text("# changed\n")
    assert provenance.git_commit(clone) == sha + "-dirty"


def test_the_collector_is_a_leaf_and_the_one_place_git_is_asked():
    tree = ast.parse((ROOT / "diffbot_mj" / "provenance.py").read_text())
    imported = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    imported |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert not any(i and (i.startswith("diffbot_mj") or i.startswith("analytic")) for i in imported), imported
    callers = [p.relative_to(ROOT).as_posix() for p in (ROOT / "diffbot_mj").rglob("*.py")
               if '"rev-parse"' in p.read_text()]
    assert callers == ["diffbot_mj/provenance.py"], callers


def _tiny_run(path):
    n = 5
    t = np.arange(n) * 1e-3
    cols = ("t", "u_L", "u_P", "i_L", "i_P", "omega_L", "omega_P", "v_B", "omega_B", "alpha", "x_B", "y_B")
    data = np.zeros((n, len(cols)))
    data[:, 0] = t
    return write_run(path, {"mujoco": Trajectory(data, cols)}, PAPER, {"scenario": "fig9"})


def test_every_metadata_record_is_named_diffbot_dot(tmp_path):
    path = _tiny_run(tmp_path / "new.mcap")
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        names = [m.name for m in make_reader(fh).iter_metadata()]
    assert names and all(n.startswith("diffbot.") for n in names), names
    assert {records.META_RUN, records.META_PARAMS, records.META_VERSIONS, records.robot_meta("mujoco"),
            records.RUN_END} <= set(names)
    v = read_run(path).metadata[records.META_VERSIONS]
    assert v["git_commit"] == (provenance.git_commit() or provenance.NO_COMMIT)
    assert v["mujoco"] == metadata.version("mujoco-core")


def test_a_log_under_the_old_names_still_reads(tmp_path):
    """A log written before the one scheme (diffbot-mj/run, diffbot-mj/robot/<name>) reads under the new names."""
    from mcap.writer import Writer

    new = _tiny_run(tmp_path / "new.mcap")
    old = tmp_path / "old.mcap"
    from mcap.reader import make_reader

    # rewrite every record, renaming the metadata to the old scheme (run_end kept: it was always diffbot.run_end)
    with open(new, "rb") as src, open(old, "wb") as dst:
        r = make_reader(src)
        w = Writer(dst)
        w.start(profile="", library="test")
        summary = r.get_summary()
        for sid, sc in summary.schemas.items():
            w.register_schema(sc.name, sc.encoding, sc.data)
        for cid, ch in summary.channels.items():
            w.register_channel(ch.topic, ch.message_encoding, ch.schema_id, ch.metadata)
        for m in r.iter_metadata():
            name = m.name
            if name != records.RUN_END:
                name = name.replace("diffbot.robot.", "diffbot-mj/robot/").replace("diffbot.", "diffbot-mj/")
            w.add_metadata(name, dict(m.metadata))
        for _, ch, msg in r.iter_messages():
            w.add_message(ch.id, msg.log_time, msg.data, msg.publish_time)
        w.finish()
    with open(old, "rb") as fh:
        assert "diffbot-mj/run" in [m.name for m in make_reader(fh).iter_metadata()]
    a, b = read_run(new), read_run(old)
    assert dict(a.metadata) == dict(b.metadata)
    assert b.metadata["diffbot-mj/run"] is b.metadata[records.META_RUN]        # old-name lookups still work
    assert records.robot_meta("mujoco") in b.metadata and "diffbot-mj/robot/mujoco" in b.metadata
    check_file(old)          # the required records are found under either name
