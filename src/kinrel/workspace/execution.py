"""Scale-out and incremental results: chunked work on one process or a Dask cluster.

A long computation (a map, the Monte Carlo of a trajectory) is cut into *chunks* of
consecutive items (cells, waypoints, static draws). :func:`run_chunks` computes them as
one checked :class:`Execution` (the options every chunked computation takes as ``execution=``)
says:

* in this process (default), chunk after chunk;
* on a local Dask cluster (``workers=N``: ``LocalCluster(n_workers=N, threads_per_worker=1,
  processes=True)`` on 127.0.0.1, closed at the end);
* on an existing Dask cluster (``scheduler="tcp://host:8786"``; its workers need kinrel
  installed).

Chunk results never depend on where they ran: a chunk's random streams are derived from
the run's seed and the *item index* (see :func:`kinrel.workspace.cell_keys`), never from the
worker, so a cluster run is bitwise equal to a single-process run.

Incremental output (``out=DIR``): ``DIR/manifest.json`` describes the run (a hash of its
full specification) and every finished chunk is written as ``DIR/chunk_<id>.npz`` (atomic
rename) as soon as it arrives. ``resume=True`` loads the finished chunks of a run with
the same specification and computes only the missing ones; a different specification is
refused. An interrupted run (killed, Ctrl-C, or stopped by ``max_chunks``) loses nothing
that was finished.
"""
from __future__ import annotations

import hashlib
import json
import os
import time
import zipfile
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from kinrel._core.display import field_item, quantity, summary
from kinrel._core.validation import KinrelError

__all__ = ["Execution", "check_execution", "run_chunks", "ChunkRun", "RunInterrupted", "stored_spec", "chunk_bounds", "open_client"]

FORMAT = "kinrel-chunks/1"
CONNECT_TIMEOUT = "4s"  # how long to try an existing scheduler's address


class RunInterrupted(KinrelError):
    """A chunked run stopped before every chunk was done (``max_chunks``); resume it.

    Attributes
    ----------
    computed : tuple of int
        Chunks computed by this run (written to the output directory).
    loaded : tuple of int
        Chunks found finished at the start (resume).
    n_chunks : int
    out : str or None
    """

    def __init__(self, message, *, computed=(), loaded=(), n_chunks=0, out=None):
        super().__init__(message)
        self.computed = tuple(computed)
        self.loaded = tuple(loaded)
        self.n_chunks = n_chunks
        self.out = out


def _count_or_none(value, name: str, least: int):
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < least:
        raise KinrelError(f"{name}: expected an integer >= {least} or None, got {value!r}")
    return int(value)


@dataclass(frozen=True)
class Execution:
    """How a chunked computation runs: chunking, scale-out, incremental output, progress.

    One checked set of options taken as ``execution=`` by :func:`kinrel.workspace.joint_map`,
    :func:`~kinrel.workspace.plane_map`, :func:`~kinrel.workspace.trajectory_reliability` and
    :func:`~kinrel.workspace.operation_reliability`. Where the chunks run never changes a
    result (random streams come from the item index); the chunk size changes nothing for maps
    and per-point values, and sets the static-draw chunks (hence the streams) of an operation
    estimate.

    Attributes
    ----------
    chunk_size : int, optional
        Items per chunk (>= 1); None: the computation's own default.
    workers : int, optional
        Run on a local Dask cluster of that many worker processes (>= 1).
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://host:port``); not with ``workers``.
    out : path, optional
        Directory for the manifest and one file per finished chunk.
    resume : bool
        Continue the run found in ``out`` (needs ``out``).
    max_chunks : int, optional
        Compute at most this many chunks in this call (>= 0), then stop with
        :class:`RunInterrupted` if chunks remain (a time-sliced run).
    tls : mapping, optional
        TLS settings for an existing scheduler (``scheduler="tls://host:port"``): ``ca_file``
        (the cluster's certificate authority), ``cert`` and ``key`` (this client's PEM
        certificate and key; ``key`` may be omitted when ``cert`` holds both). They become a
        ``distributed.security.Security(require_encryption=True, ...)``. A scheduler runs what
        it is sent and the client unpickles what it returns: use only clusters you trust.
    progress : callable, optional
        Called with ``{"fraction", "label", "chunks_done", "chunks"}`` after every chunk.
        It observes the run and changes nothing in it, like the scale-out options, so it
        travels with them rather than as one more keyword of every computation.

    Raises
    ------
    KinrelError
        At construction, naming the first bad field.
    """

    chunk_size: int | None = None
    workers: int | None = None
    scheduler: str | None = None
    out: str | os.PathLike | None = None
    resume: bool = False
    max_chunks: int | None = None
    progress: Callable[[dict], None] | None = None
    tls: Mapping[str, str] | None = None

    def __post_init__(self):
        object.__setattr__(self, "chunk_size", _count_or_none(self.chunk_size, "chunk_size", 1))
        object.__setattr__(self, "workers", _count_or_none(self.workers, "workers", 1))
        object.__setattr__(self, "max_chunks", _count_or_none(self.max_chunks, "max_chunks", 0))
        if self.workers is not None and self.scheduler is not None:
            raise KinrelError("workers/scheduler: give either a number of local workers or a scheduler address, not both")
        if self.scheduler is not None:
            addr = self.scheduler
            if not isinstance(addr, str) or ("://" not in addr and ":" not in addr):
                raise KinrelError(f"scheduler: expected an address like tcp://127.0.0.1:8786, got {addr!r}")
        if self.tls is not None:
            object.__setattr__(self, "tls", _check_tls(self.tls, self.scheduler))
        elif isinstance(self.scheduler, str) and self.scheduler.startswith("tls://"):
            raise KinrelError("tls: a tls:// scheduler needs the TLS files (tls={'ca_file': ..., 'cert': ..., 'key': ...}; "
                              "--tls-ca-file, --tls-cert, --tls-key)")
        if not isinstance(self.resume, (bool, np.bool_)):
            raise KinrelError(f"resume: expected True or False, got {self.resume!r}")
        object.__setattr__(self, "resume", bool(self.resume))
        if self.resume and self.out is None:
            raise KinrelError("resume: needs the output directory of the interrupted run (out / --out)")
        if self.progress is not None and not callable(self.progress):
            raise KinrelError(f"progress: expected a callable taking a dict, or None, got {self.progress!r}")

    @property
    def distributed(self) -> bool:
        """Whether the chunks go to a Dask cluster."""
        return self.workers is not None or self.scheduler is not None

    def with_chunk_size(self, default: int) -> "Execution":
        """These options with ``chunk_size = default`` where none was given."""
        return self if self.chunk_size is not None else replace(self, chunk_size=default)

    def inside(self, name: str) -> "Execution":
        """These options with the output in the sub-directory ``out/name`` (unchanged without ``out``)."""
        return self if self.out is None else replace(self, out=str(Path(self.out) / name))


_TLS_KEYS = ("ca_file", "cert", "key")


def _check_tls(tls, scheduler) -> dict:
    """The checked TLS settings: known keys, existing files, a tls:// scheduler."""
    if not isinstance(tls, Mapping):
        raise KinrelError(f"tls: expected a mapping with ca_file, cert and key, got {type(tls).__name__}")
    unknown = sorted(set(tls) - set(_TLS_KEYS))
    if unknown:
        raise KinrelError(f"tls: unknown key(s) {', '.join(map(str, unknown))}; expected {', '.join(_TLS_KEYS)}")
    out = {k: os.fspath(v) for k, v in tls.items() if v is not None}
    for k in ("ca_file", "cert"):
        if k not in out:
            raise KinrelError(f"tls: expected {k} (a PEM file), got none")
    for k, v in out.items():
        if not os.path.isfile(v):
            raise KinrelError(f"tls.{k}: expected an existing PEM file, got {v!r}")
    if not isinstance(scheduler, str) or not scheduler.startswith("tls://"):
        raise KinrelError(f"tls: only for a tls:// scheduler address, got {scheduler!r}")
    return out


def check_execution(execution) -> Execution:
    """``execution`` as an :class:`Execution` (None: the defaults)."""
    if execution is None:
        return Execution()
    if not isinstance(execution, Execution):
        raise KinrelError(f"execution: expected a kinrel.workspace.Execution or None, got {type(execution).__name__}; "
                          "build one with Execution(chunk_size=..., workers=..., out=...)")
    return execution


@summary("n_chunks", field_item(lambda c: len(c.computed), "computed"), field_item(lambda c: len(c.loaded), "loaded"), "where",
         quantity(None, "elapsed_s", "s", fmt=".3g"), "out")
@dataclass(frozen=True, eq=False)
class ChunkRun:
    """Outcome of :func:`run_chunks`.

    Attributes
    ----------
    results : tuple of dict
        Each chunk's arrays, in chunk order.
    n_chunks : int
    computed : tuple of int
        Chunk ids computed in this run.
    loaded : tuple of int
        Chunk ids read back from the output directory (resume).
    where : str
        ``"local"``, ``"LocalCluster(workers=N)"`` or the scheduler address.
    elapsed_s : float
    out : str or None
    """

    results: tuple
    n_chunks: int
    computed: tuple
    loaded: tuple
    where: str
    elapsed_s: float
    out: str | None

    def info(self) -> dict:
        return {"chunks": self.n_chunks, "chunks_computed": len(self.computed), "chunks_loaded": len(self.loaded),
                "computed_chunk_ids": list(self.computed), "run_on": self.where, "out": self.out,
                "run_elapsed_s": self.elapsed_s}


def chunk_bounds(n_items: int, chunk_size: int) -> list[tuple[int, int]]:
    """(start, stop) of each chunk of ``n_items`` consecutive items."""
    if isinstance(chunk_size, bool) or not isinstance(chunk_size, (int, np.integer)) or chunk_size < 1:
        raise KinrelError(f"chunk_size: expected an integer >= 1, got {chunk_size!r}")
    return [(s, min(n_items, s + int(chunk_size))) for s in range(0, n_items, int(chunk_size))]


def _hash(spec: Mapping) -> str:
    text = json.dumps(spec, sort_keys=True, default=_json_default)
    return hashlib.sha256(text.encode()).hexdigest()


def _json_default(x):
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer, np.bool_)):
        return x.item()
    return repr(x)


def stored_spec(out) -> dict | None:
    """The specification recorded in ``out/manifest.json``, or None."""
    p = Path(out) / "manifest.json"
    if not p.exists():
        return None
    try:
        return json.loads(p.read_text(encoding="utf-8")).get("spec")
    except (OSError, ValueError):
        return None


def _chunk_path(out: Path, cid: int) -> Path:
    return out / f"chunk_{cid:06d}.npz"


def _write_chunk(out: Path, cid: int, arrays: Mapping[str, np.ndarray], meta: Mapping) -> None:
    tmp = out / f".chunk_{cid:06d}.{os.getpid()}.tmp.npz"
    arrays = {k: np.asarray(v) for k, v in arrays.items()}
    meta = {**meta, "shapes": {k: list(v.shape) for k, v in arrays.items()}}
    np.savez(tmp, __meta__=np.array(json.dumps(meta, default=_json_default)), **arrays)
    os.replace(tmp, _chunk_path(out, cid))


def _read_chunk(out: Path, cid: int, spec_hash: str | None = None) -> tuple[dict | None, str]:
    """(arrays, "") of a finished chunk that belongs to this run; (None, why) for a missing, damaged or foreign one."""
    p = _chunk_path(out, cid)
    if not p.exists():
        return None, ""
    try:
        with np.load(p, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files if k != "__meta__"}
            meta = json.loads(str(z["__meta__"])) if "__meta__" in z.files else {}
    except (OSError, ValueError, EOFError, KeyError, TypeError, zipfile.BadZipFile) as exc:  # truncated, not an npz
        return None, f"unreadable ({type(exc).__name__})"
    if not isinstance(meta, dict):
        return None, "no run identity"
    if spec_hash is not None and meta.get("spec_hash") != spec_hash:
        return None, "from another run (its identity differs: study, grid, method, seed or kinrel version)"
    shapes = meta.get("shapes")
    if not arrays or not isinstance(shapes, dict) or {k: list(v.shape) for k, v in arrays.items()} != shapes:
        return None, "wrong shape (its arrays differ from those the chunk recorded when written)"
    return arrays, ""


def _consistent(results: list, loaded: list[int]) -> list[int]:
    """Loaded chunks whose array names or trailing shapes differ from the first loaded one."""
    if not loaded:
        return []
    ref = {k: v.shape[1:] + (v.dtype.kind,) for k, v in results[loaded[0]].items()}
    return [cid for cid in loaded[1:] if {k: v.shape[1:] + (v.dtype.kind,) for k, v in results[cid].items()} != ref]


def _prepare_out(out, spec, n_chunks, chunk_size, n_items, resume, label) -> tuple[Path, dict]:
    from kinrel import __version__

    d = Path(out)
    man = d / "manifest.json"
    h = _hash({**spec, "kinrel_version": __version__})
    record = {"format": FORMAT, "label": label, "spec_hash": h, "n_items": n_items, "chunk_size": chunk_size,
              "n_chunks": n_chunks, "kinrel_version": __version__, "spec": spec}
    if d.exists() and not d.is_dir():
        raise KinrelError(f"out: {str(d)!r} exists and is not a directory")
    if man.exists():
        try:
            old = json.loads(man.read_text(encoding="utf-8"))
        except ValueError:
            raise KinrelError(f"out: {str(man)!r} is not a kinrel manifest") from None
        if not resume:
            raise KinrelError(f"out: {str(d)!r} already holds a run; pass resume (--resume) to continue it, "
                              "or choose another output directory")
        if not isinstance(old, dict) or old.get("spec_hash") != h or old.get("n_chunks") != n_chunks:
            raise KinrelError(f"resume: the run in {str(d)!r} has a different specification (study, grid, method, "
                              "seed, chunk size or kinrel version); start a new output directory")
        return d, old
    if d.exists() and any(d.glob("chunk_*.npz")):
        raise KinrelError(f"out: {str(d)!r} holds chunk files but no manifest; choose an empty directory")
    d.mkdir(parents=True, exist_ok=True)
    tmp = d / ".manifest.tmp"
    tmp.write_text(json.dumps(record, indent=1, sort_keys=True, default=_json_default), encoding="utf-8")
    os.replace(tmp, man)
    return d, record


def _silence_numba_threads():
    try:
        import numba

        numba.set_num_threads(1)
    except Exception:  # noqa: BLE001 - only an optimisation
        pass


def _remote(func, job, cid, start, stop):
    """Run one chunk on a Dask worker (one Numba thread: the worker is one process)."""
    _silence_numba_threads()
    t = time.perf_counter()
    res = func(job, start, stop)
    return cid, res, time.perf_counter() - t


def open_client(execution: Execution):
    """(client, cluster or None, description) for a Dask run of ``execution`` (workers or scheduler)."""
    if not execution.distributed:
        raise KinrelError("execution: expected workers or a scheduler address for a Dask run, got neither")
    try:
        import logging

        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise KinrelError("distributed: dask[distributed] is not installed (pip install 'kinrel[distributed]')") from None
    if execution.scheduler is not None:
        addr = execution.scheduler
        kwargs: dict[str, Any] = {}
        if execution.tls is not None:
            from distributed.security import Security

            t = execution.tls
            kwargs["security"] = Security(require_encryption=True, tls_ca_file=t["ca_file"], tls_client_cert=t["cert"],
                                          tls_client_key=t.get("key"))
        try:
            client = Client(addr, timeout=CONNECT_TIMEOUT, **kwargs)
        except (OSError, TimeoutError, ValueError, TypeError) as exc:
            raise KinrelError(f"scheduler: cannot connect to {addr!r} ({type(exc).__name__}: {exc})") from None
        return client, None, addr
    workers = execution.workers
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address=None, silence_logs=logging.ERROR)
    try:
        client = Client(cluster)
    except Exception:
        cluster.close()
        raise
    return client, cluster, f"LocalCluster(workers={workers})"


def run_chunks(
    func: Callable[[Any, int, int], dict],
    job: Any,
    n_items: int,
    *,
    spec: Mapping,
    execution: Execution,
    label: str = "chunks",
) -> ChunkRun:
    """Compute ``func(job, start, stop)`` for every chunk, locally or on Dask, incrementally.

    Parameters
    ----------
    func : callable
        A module-level function (picklable by reference) returning a dict of arrays whose
        leading size is ``stop - start``.
    job : object
        Its first argument (picklable); scattered once to every worker.
    n_items : int
        Number of items (cells, waypoints, draws).
    spec : mapping
        JSON-ready description of everything the results depend on; its hash identifies
        the run in ``execution.out`` (resume refuses a different one).
    execution : Execution
        Chunk size (required here: callers fill their default with
        :meth:`Execution.with_chunk_size`), where to run, output directory, resume,
        ``max_chunks`` (raises :class:`RunInterrupted` if chunks remain) and progress.
    label : str

    Returns
    -------
    ChunkRun
    """
    t0 = time.perf_counter()
    if execution.chunk_size is None:
        raise KinrelError("chunk_size: expected an integer >= 1 for run_chunks, got None "
                          "(fill the default with Execution.with_chunk_size)")
    chunk_size, out, progress = execution.chunk_size, execution.out, execution.progress
    bounds = chunk_bounds(int(n_items), chunk_size)
    n_chunks = len(bounds)
    results: list = [None] * n_chunks
    loaded: list[int] = []
    outdir = None
    spec_hash = None
    if out is not None:
        outdir, record = _prepare_out(out, dict(spec), n_chunks, chunk_size, int(n_items), execution.resume, label)
        spec_hash = record["spec_hash"]
        damaged = []
        for cid in range(n_chunks):
            r, why = _read_chunk(outdir, cid, spec_hash)
            if r is not None:
                results[cid] = r
                loaded.append(cid)
            elif why:
                damaged.append((cid, why))
        for cid in _consistent(results, loaded):
            results[cid] = None
            loaded.remove(cid)
            damaged.append((cid, "arrays unlike the other chunks'"))
        if damaged:
            import warnings

            from kinrel._core.validation import KinrelWarning

            text = "; ".join(f"{_chunk_path(outdir, c).name}: {why}" for c, why in sorted(damaged)[:5])
            warnings.warn(f"resume: {len(damaged)} chunk file(s) in {str(outdir)!r} not used and computed again "
                          f"({text}{' ...' if len(damaged) > 5 else ''})", KinrelWarning, stacklevel=2)
    pending = [cid for cid in range(n_chunks) if results[cid] is None]
    todo = pending if execution.max_chunks is None else pending[: execution.max_chunks]
    computed: list[int] = []
    done = [len(loaded)]

    def finish(cid, res, secs):
        results[cid] = res
        computed.append(cid)
        if outdir is not None:
            _write_chunk(outdir, cid, res, {"chunk": cid, "bounds": bounds[cid], "seconds": secs, "spec_hash": spec_hash,
                                            "pid": os.getpid(), "time": time.time()})
        done[0] += 1
        if progress is not None:
            progress({"fraction": done[0] / max(n_chunks, 1), "label": label, "chunks_done": done[0],
                      "chunks": n_chunks})

    where = "local"
    if todo and execution.distributed:
        client, cluster, where = open_client(execution)
        futures = []
        try:
            from dask.distributed import as_completed

            jf = client.scatter(job, broadcast=True)
            futures = [client.submit(_remote, func, jf, cid, *bounds[cid], pure=False, key=f"{label}-{cid}-{os.getpid()}-{time.time_ns()}")
                       for cid in todo]
            for fut in as_completed(futures):
                cid, res, secs = fut.result()
                finish(cid, res, secs)
        finally:
            for f in futures:
                if not f.done():
                    f.cancel()
            client.close()
            if cluster is not None:
                cluster.close()
    else:
        for cid in todo:
            t = time.perf_counter()
            res = func(job, *bounds[cid])
            finish(cid, res, time.perf_counter() - t)
    missing = [cid for cid in range(n_chunks) if results[cid] is None]
    if missing:
        raise RunInterrupted(
            f"{label}: stopped after {len(computed)} chunk(s) this run ({n_chunks - len(missing)} of {n_chunks} done"
            f"{'' if outdir is None else ', saved in ' + str(outdir)}); continue with resume (--resume)",
            computed=computed, loaded=loaded, n_chunks=n_chunks, out=None if outdir is None else str(outdir))
    return ChunkRun(tuple(results), n_chunks, tuple(sorted(computed)), tuple(loaded), where,
                    time.perf_counter() - t0, None if outdir is None else str(outdir))
