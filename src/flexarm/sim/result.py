"""`SimulationResult`: the one result type, and its open on-disk format.

Arrays are time-major: row k is the controller sample t_k = k·Ts.  On disk a result is
a CSV file (one column per signal component, 17 significant digits, so it reloads
bit-identically) beside a JSON file of metadata (parameters, scenario, seed, flexarm
version, status); both readable without flexarm.  With xarray installed, a ``.nc``
path writes NetCDF instead.
"""

from __future__ import annotations

import hashlib
import io
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._io import atomic_path, write_bytes, write_text
from ..errors import ResultFileError
from ..status import RUN_STATUSES, Status

FORMAT = "flexarm-result-2"  # 2: the JSON describes the CSV (rows, columns, sha256)
FORMATS = ("flexarm-result-1", FORMAT)
_META_KEYS = (
    "format",
    "status",
    "t_fail",
    "message",
    "fail_component",
    "last_state",
    "coordinate_names",
    "diagnostic_shapes",
    "metadata",
)

SIGNALS = ("q", "qdot", "y", "y_ref", "ydot_ref", "u", "u_ex", "u_in", "f_d")


@dataclass
class SimulationResult:
    """Time histories of one closed-loop run.

    Attributes
    ----------
    time : (K,) controller sample instants t_k (s)
    q, qdot : (K, N) generalised coordinates and rates at t_k
    y, y_ref, ydot_ref : (K, n) outputs y = θ + Cδ (rad), reference and its rate
    u, u_ex, u_in : (K, n) applied torque (held on [t_k, t_k+1)) and its parts (N m)
    f_d : (K, n) disturbance torque at t_k (N m)
    tau : (K, n) joint torque the actuator applies on [t_k, t_k+1) (N m): u through the
        plant's actuator effects (:mod:`flexarm.sim.effects`); equal to ``u`` when no
        actuator effect is set (then it is not written to files, and a file without it
        loads with tau = u)
    diagnostics : dict of (K, n) arrays: ``omega_norm`` (column norms of ω̂),
        ``nn_estimate`` (ω̂ᵀϑ), ``observer_estimate`` (D̂), ``true_unknown``
        (ÿ − B u_ex, the lumped term they estimate), ...
    status : :class:`flexarm.Status`, ``Status.OK`` or ``Status.DIVERGED`` (a str: compares
        equal to "ok" / "diverged"; a word given here is converted)
    t_fail : time of divergence (s) or None
    message : human-readable status
    fail_component : name of the state component that failed, or None
    last_state : the last finite state [q, q̇]
    metadata : parameters, scenario, controller, seed, flexarm version...
    """

    time: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    y: np.ndarray
    y_ref: np.ndarray
    ydot_ref: np.ndarray
    u: np.ndarray
    u_ex: np.ndarray
    u_in: np.ndarray
    f_d: np.ndarray
    diagnostics: dict[str, np.ndarray] = field(default_factory=dict)
    status: Status = Status.OK
    t_fail: float | None = None
    message: str = "ok"
    fail_component: str | None = None
    last_state: np.ndarray | None = None
    coordinate_names: tuple[str, ...] = ()
    metadata: dict[str, Any] = field(default_factory=dict)
    tau: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.status not in RUN_STATUSES:
            raise ValueError(
                f"SimulationResult.status must be 'ok' or 'diverged', got {self.status!r}"
            )
        self.status = Status(self.status)
        if self.tau is None:
            self.tau = np.array(self.u, copy=True)
        if self.status == "ok":
            for name in (*SIGNALS, "tau"):
                if not np.all(np.isfinite(getattr(self, name))):
                    raise ValueError(f"SimulationResult: non-finite {name} with status 'ok'")

    # ---------------------------------------------------------------- views
    @property
    def success(self) -> bool:
        return self.status == "ok"

    @property
    def e(self) -> np.ndarray:
        """Tracking error y − y_r (rad), shape (K, n)."""
        return self.y - self.y_ref

    @property
    def tip_deflection(self) -> np.ndarray | None:
        """w_i(l_i, t_k) = Σ_j φ_ij(l_i) δ_ij per link (m), shape (K, n); None without the
        ``tip_shape_values`` metadata."""
        vals = self.metadata.get("tip_shape_values")
        if vals is None:
            return None
        n = self.n
        out = np.zeros((self.q.shape[0], n))
        col = n
        for i, ev in enumerate(vals):
            m = len(ev)
            if m:
                out[:, i] = self.q[:, col : col + m] @ np.asarray(ev, dtype=float)
            col += m
        return out

    @property
    def y_r(self) -> np.ndarray:
        return self.y_ref

    @property
    def n(self) -> int:
        return self.y.shape[1]

    def __len__(self) -> int:
        return self.time.shape[0]

    # ------------------------------------------------------------------- io
    def _signals(self) -> tuple[str, ...]:
        """The signals written to files: tau only where it differs from u."""
        same = self.tau is None or np.array_equal(self.tau, self.u)
        return SIGNALS if same else (*SIGNALS, "tau")

    def _columns(self) -> tuple[list[str], np.ndarray]:
        names: list[str] = ["time"]
        cols = [self.time[:, None]]
        coord = list(self.coordinate_names) or [f"q{i}" for i in range(self.q.shape[1])]
        for sig in self._signals():
            arr = getattr(self, sig)
            if sig in ("q", "qdot"):
                labels = coord
            else:
                labels = [str(i + 1) for i in range(arr.shape[1])]
            names += [f"{sig}[{lab}]" for lab in labels]
            cols.append(arr)
        for key in sorted(self.diagnostics):
            arr = np.asarray(self.diagnostics[key])
            arr2 = arr.reshape(arr.shape[0], -1)
            names += [f"diag.{key}[{j + 1}]" for j in range(arr2.shape[1])]
            cols.append(arr2)
        return names, np.hstack(cols) if cols else np.zeros((0, 0))

    def _meta(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "status": self.status.value,
            "t_fail": self.t_fail,
            "message": self.message,
            "fail_component": self.fail_component,
            "last_state": None if self.last_state is None else [float(x) for x in self.last_state],
            "coordinate_names": list(self.coordinate_names),
            "diagnostic_shapes": {
                k: list(np.asarray(a).shape[1:]) for k, a in self.diagnostics.items()
            },
            "metadata": self.metadata,
        }

    def save(self, path: str | Path) -> Path:
        """Write ``path`` (.csv + .json beside it, or .nc with xarray); atomic."""
        path = Path(path)
        if path.suffix == ".nc":
            return self._save_netcdf(path)
        if path.suffix != ".csv":
            path = path.with_suffix(".csv")
        names, table = self._columns()
        buf = io.StringIO()
        np.savetxt(buf, table, delimiter=",", header=",".join(names), comments="", fmt="%.17g")
        data = buf.getvalue().encode("utf-8")
        meta = self._meta()
        # what load() needs to recognise a damaged CSV or a JSON of another run
        meta["data"] = {
            "file": path.name,
            "rows": int(table.shape[0]),
            "columns": names,
            "sha256": hashlib.sha256(data).hexdigest(),
        }
        write_bytes(path, data)
        write_text(path.with_suffix(".json"), json.dumps(meta, indent=2, default=_json_default))
        return path

    def _save_netcdf(self, path: Path) -> Path:
        import xarray as xr

        coord = list(self.coordinate_names) or [f"q{i}" for i in range(self.q.shape[1])]
        ds = xr.Dataset(
            coords={"time": self.time, "coordinate": coord, "joint": np.arange(1, self.n + 1)}
        )
        for sig in self._signals():
            dims = ("time", "coordinate") if sig in ("q", "qdot") else ("time", "joint")
            ds[sig] = (dims, getattr(self, sig))
        for k, a in self.diagnostics.items():
            a = np.asarray(a)
            ds[f"diag_{k}"] = (("time", *[f"diag_{k}_{i}" for i in range(a.ndim - 1)]), a)
        ds.attrs["flexarm"] = json.dumps(self._meta(), default=_json_default)
        with atomic_path(path) as tmp:
            ds.to_netcdf(tmp, engine="h5netcdf")
        return path

    @classmethod
    def load(cls, path: str | Path) -> SimulationResult:
        """Read a result written by :meth:`save`.

        Raises :class:`~flexarm.errors.ResultFileError` (naming the file) for a missing,
        unreadable or damaged file, and for a CSV and JSON that do not belong together:
        the JSON records the CSV's row count, columns and SHA-256.
        """
        path = Path(path)
        if path.suffix == ".nc":
            try:
                return cls._load_netcdf(path)
            except ResultFileError:
                raise
            except Exception as exc:
                raise ResultFileError(
                    f"SimulationResult.load: {path}: cannot read NetCDF result "
                    f"({type(exc).__name__}: {exc})"
                ) from None
        path = path.with_suffix(".csv")
        jpath = path.with_suffix(".json")
        meta = _read_meta(jpath)
        raw = _read_bytes(path)

        def bad(what: str) -> ResultFileError:
            return ResultFileError(f"SimulationResult.load: {path}: {what}")

        info = meta.get("data")
        if meta["format"] == FORMAT:
            if not isinstance(info, dict) or not {"rows", "columns", "sha256"} <= set(info):
                raise ResultFileError(
                    f"SimulationResult.load: {jpath}: key 'data' (rows, columns, sha256) "
                    "missing or incomplete"
                )
            digest = hashlib.sha256(raw).hexdigest()
            if digest != info["sha256"]:
                raise bad(
                    f"the data do not match {jpath.name} (SHA-256 {digest[:12]}... != recorded "
                    f"{str(info['sha256'])[:12]}...): the CSV was changed, truncated or belongs "
                    "to another run"
                )
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise bad(f"not UTF-8 text (byte {exc.start})") from None
        lines = text.split("\n", 1)
        header = lines[0].strip().split(",")
        body = lines[1] if len(lines) > 1 else ""
        if len(set(header)) != len(header) or header[0] != "time":
            raise bad(f"bad header (first column must be 'time', names unique): {lines[0][:80]!r}")
        if isinstance(info, dict) and "columns" in info and header != list(info["columns"]):
            raise bad(f"columns differ from those recorded in {jpath.name}")
        try:
            table = np.loadtxt(io.StringIO(body), delimiter=",", ndmin=2)
        except ValueError as exc:
            raise bad(f"malformed data ({exc})") from None
        if table.size == 0:
            table = np.zeros((0, len(header)))
        if table.shape[1] != len(header):
            raise bad(f"{table.shape[1]} data columns, header has {len(header)}")
        if isinstance(info, dict) and "rows" in info and table.shape[0] != info["rows"]:
            raise bad(f"{table.shape[0]} rows, {jpath.name} records {info['rows']}")
        cols = {name: table[:, i] for i, name in enumerate(header)}

        def group(prefix):
            keys = [h for h in header if h.startswith(prefix + "[")]
            return (
                np.column_stack([cols[k] for k in keys]) if keys else np.zeros((table.shape[0], 0))
            )

        kw = {sig: group(sig) for sig in SIGNALS}
        tau = group("tau")
        if tau.shape[1]:
            if tau.shape[1] != kw["u"].shape[1]:
                raise bad(f"{tau.shape[1]} columns for tau, expected {kw['u'].shape[1]}")
            kw["tau"] = tau
        N = len(meta["coordinate_names"]) or kw["q"].shape[1]
        n = kw["y"].shape[1]
        for sig in SIGNALS:
            want = N if sig in ("q", "qdot") else n
            if kw[sig].shape[1] != want or (sig != "f_d" and want == 0):
                raise bad(f"{kw[sig].shape[1]} columns for {sig}, expected {want}")
        diags = {}
        try:
            for k, shape in meta["diagnostic_shapes"].items():
                arr = group(f"diag.{k}")
                diags[k] = arr.reshape((table.shape[0], *shape))
            return cls._from_meta(cols["time"], kw, diags, meta)
        except (ValueError, TypeError, AttributeError) as exc:
            raise bad(f"inconsistent with {jpath.name}: {exc}") from None

    @classmethod
    def _load_netcdf(cls, path: Path) -> SimulationResult:
        import xarray as xr

        with xr.open_dataset(path, engine="h5netcdf") as ds:
            ds = ds.load()
        meta = json.loads(ds.attrs["flexarm"])
        kw = {sig: ds[sig].values for sig in SIGNALS}
        if "tau" in ds:
            kw["tau"] = ds["tau"].values
        diags = {k: ds[f"diag_{k}"].values for k in meta["diagnostic_shapes"]}
        return cls._from_meta(ds["time"].values, kw, diags, meta)

    @classmethod
    def _from_meta(cls, time, kw, diags, meta) -> SimulationResult:
        return cls(
            time=np.asarray(time),
            diagnostics=diags,
            status=meta["status"],
            t_fail=meta["t_fail"],
            message=meta["message"],
            fail_component=meta["fail_component"],
            last_state=None if meta["last_state"] is None else np.array(meta["last_state"]),
            coordinate_names=tuple(meta["coordinate_names"]),
            metadata=meta["metadata"],
            **kw,
        )


def _read_bytes(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise ResultFileError(f"SimulationResult.load: {path}: file not found") from None
    except OSError as exc:
        raise ResultFileError(
            f"SimulationResult.load: {path}: cannot read ({exc.strerror or exc})"
        ) from None


def _read_meta(jpath: Path) -> dict:
    raw = _read_bytes(jpath)
    try:
        meta = json.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise ResultFileError(
            f"SimulationResult.load: {jpath}: not UTF-8 text (byte {exc.start})"
        ) from None
    except json.JSONDecodeError as exc:
        raise ResultFileError(f"SimulationResult.load: {jpath}: invalid JSON ({exc})") from None
    if not isinstance(meta, dict):
        raise ResultFileError(f"SimulationResult.load: {jpath}: expected a JSON object")
    missing = [k for k in _META_KEYS if k not in meta]
    if missing:
        raise ResultFileError(f"SimulationResult.load: {jpath}: missing keys {', '.join(missing)}")
    if meta["format"] not in FORMATS:
        raise ResultFileError(
            f"SimulationResult.load: {jpath}: unknown format {meta['format']!r} "
            f"(this flexarm reads {', '.join(FORMATS)})"
        )
    if not isinstance(meta["diagnostic_shapes"], dict) or not isinstance(
        meta["coordinate_names"], list
    ):
        raise ResultFileError(
            f"SimulationResult.load: {jpath}: diagnostic_shapes must be an object and "
            "coordinate_names a list"
        )
    return meta


def _json_default(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")
