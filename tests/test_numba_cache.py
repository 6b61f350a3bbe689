"""The Numba cache location: kinrel imports and runs where neither its folder nor the home is writable."""
import os
import shutil
import subprocess
import sys
from pathlib import Path

import kinrel
from kinrel._core.numbacache import numba_cache_dir

PACKAGE = Path(kinrel.__file__).resolve().parent


def _unwritable_copy(tmp_path: Path) -> Path:
    """A copy of the package in which no ``__pycache__`` folder can be made (a file of that name
    in every folder: refused even to root, unlike permission bits)."""
    site = tmp_path / "site"
    shutil.copytree(PACKAGE, site / "kinrel", ignore=shutil.ignore_patterns("__pycache__"))
    for d in [site / "kinrel", *(p for p in (site / "kinrel").rglob("*") if p.is_dir())]:
        (d / "__pycache__").write_text("not a folder")
    return site


def test_a_temporary_cache_when_package_and_home_are_read_only(tmp_path):
    site = _unwritable_copy(tmp_path)
    home = tmp_path / "home-is-a-file"
    home.write_text("")
    (tmp_path / "tmp").mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME")}
    env.update(PYTHONPATH=str(site), HOME=str(home), TMPDIR=str(tmp_path / "tmp"), PYTHONDONTWRITEBYTECODE="1")
    code = ("import os, kinrel; import kinrel.geometry.kinematics as k; "
            "print(os.environ['NUMBA_CACHE_DIR']); print(k.__file__)")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-1500:]  # without the fallback: "cannot cache function ...: no locator"
    cache, module = out.stdout.split()
    assert Path(cache).parent == tmp_path / "tmp" and Path(module).is_relative_to(site)


_USE = ("import json, numpy as np; from kinrel.geometry.robots import get_robot; "
        "from kinrel.geometry import kernels as K; from kinrel.geometry.kinematics import fk; "
        "T = fk(get_robot('puma560'), np.zeros(6)); "
        "print(json.dumps({'hits': sum(K.fk_poses.stats.cache_hits.values()), "
        "'misses': sum(K.fk_poses.stats.cache_misses.values()), 'T': T.tolist()}))")


def test_a_read_only_install_compiles_once_into_the_user_cache(tmp_path):
    """Installed read-only (a system site-packages): the kernels are compiled into the user-wide
    cache on first use and loaded from it by the next process, not compiled again."""
    import json

    site = _unwritable_copy(tmp_path)
    xdg = tmp_path / "xdg"
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME")}
    env.update(PYTHONPATH=str(site), XDG_CACHE_HOME=str(xdg), HOME=str(tmp_path), PYTHONDONTWRITEBYTECODE="1")
    runs = []
    for _ in range(2):
        out = subprocess.run([sys.executable, "-c", _USE], env=env, capture_output=True, text=True, cwd=tmp_path)
        assert out.returncode == 0, out.stderr[-1500:]
        runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
    assert (runs[0]["hits"], runs[0]["misses"]) == (0, 1)  # compiled ...
    assert (runs[1]["hits"], runs[1]["misses"]) == (1, 0)  # ... then loaded
    assert runs[0]["T"] == runs[1]["T"]
    cached = list((xdg / "numba").rglob("kernels.fk_poses-*.nbc"))
    assert cached and not list(site.rglob("*.nbi"))  # in the user cache, nothing written into the install


def test_numba_keeps_its_own_cache_when_it_has_one(tmp_path, monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    (tmp_path / "pkg").mkdir()
    assert numba_cache_dir(tmp_path / "pkg") == ("in-tree", tmp_path / "pkg" / "__pycache__")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    site = _unwritable_copy(tmp_path)
    assert numba_cache_dir(site / "kinrel") == ("user-wide", tmp_path / "xdg" / "numba")
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "mine"))
    assert numba_cache_dir(site / "kinrel") == ("NUMBA_CACHE_DIR", tmp_path / "mine")


# ----------------------------------------------------------------------------- stale kernels
_PKG_A = "import numba\nfrom stalepkg.b import g\n\n\n@numba.njit(cache=True)\ndef f(x):\n    return g(x)\n"
_PKG_B = "import numba\n\n\n@numba.njit(cache=True)\ndef g(x):\n    return x + {k}\n"
_RUN = ("import sys; from kinrel._core.numbacache import refresh_stale; "
        "refresh_stale(sys.argv[1]) if sys.argv[2] == 'refresh' else None; "
        "from stalepkg.a import f; print(f(1))")


def test_a_changed_dependency_is_compiled_again(tmp_path, monkeypatch):
    """Numba keys a cached function by its own file only: f in a.py inlines g from b.py, so after
    b.py changes Numba alone serves the old f (the bug); kinrel's index deletes the stale kernels."""
    pkg = tmp_path / "stalepkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text(_PKG_A)
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["PYTHONPATH"] = os.pathsep.join([str(tmp_path), *sys.path])

    def run(k, mode):
        (pkg / "b.py").write_text(_PKG_B.format(k=k))
        os.utime(pkg / "b.py", ns=(10**18 + k, 10**18 + k))  # a new modification time, whatever the clock
        out = subprocess.run([sys.executable, "-c", _RUN, str(pkg), mode], env=env, capture_output=True, text=True,
                             check=True)
        return int(out.stdout)

    assert run(1, "numba alone") == 2
    assert run(2, "numba alone") == 2  # stale: 1 + 2 is 3
    assert run(3, "refresh") == 4  # the index sees b.py changed and drops the cached f and g
    assert run(3, "refresh") == 4 and "b.py" in (pkg / "__pycache__" / "kinrel-kernels.stamp").read_text()


def test_the_index_deletes_only_on_a_change_and_finds_numbas_folders(tmp_path, monkeypatch):
    from numba.core.caching import UserWideCacheLocator

    from kinrel._core.numbacache import refresh_stale

    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    site = _unwritable_copy(tmp_path)  # user-wide: folder names are Numba's
    pkg = site / "kinrel"
    kernel = pkg / "geometry" / "kernels.py"  # a file holding njit kernels
    folder = tmp_path / "xdg" / "numba" / UserWideCacheLocator.get_suitable_cache_subpath(str(kernel))

    def fake_cache():
        folder.mkdir(parents=True, exist_ok=True)
        for name in ("kernels.fk-1.py311.nbi", "kernels.fk-1.py311.1.nbc"):
            (folder / name).write_text("")

    fake_cache()
    assert refresh_stale(pkg) == 2  # no index yet: whatever is there has unknown provenance
    fake_cache()
    assert refresh_stale(pkg) == 0 and len(list(folder.iterdir())) == 2  # fresh: kept
    os.utime(kernel, ns=(10**18, 10**18))
    assert refresh_stale(pkg) == 2  # a kernel source changed
    fake_cache()
    (pkg / "__init__.py").write_text((pkg / "__init__.py").read_text().replace('"0.1.0"', '"0.1.1"'))
    assert refresh_stale(pkg) == 2  # another version
    (pkg / "cli" / "assess.py").write_text("# not a kernel file\n")
    fake_cache()
    assert refresh_stale(pkg) == 0  # editing a file without kernels keeps the cache
