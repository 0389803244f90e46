"""One sample of an EMG armband worn on the pilot's forearm (§4.1): the input stream "armband".

    ArmbandSample(t, q=None, gyro=None, accel=None, emg=(0,) * 8, pose=0)

Fields
    t       s, the armband program's clock: increasing within one stream (not the flight clock)
    q       forearm attitude (w, x, y, z), forearm frame -> world, in the thesis's convention
            (world z up; forearm x along the forearm toward the hand, y to the thumb side with the
            palm down, z out of the back of the hand). None when the band sends raw IMU only.
    gyro    rad/s, forearm frame (raw IMU; None when q is given and the IMU is not)
    accel   m/s^2, specific force in the forearm frame (about +g on z when held level, palm down)
    emg     the 8 EMG channels, signed 8-bit values (-128..127)
    pose    the band's pose code, Table 4.2: 0 rest, 1 fist, 2 wave in, 3 wave out,
            4 spread fingers, 5 double tap, 6 unknown (the band is not worn)

Tilting the hand down is a positive pitch (the vehicle pitches nose down and flies forward);
rolling the wrist clockwise seen from the elbow is a positive roll (the vehicle banks right).
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, replace
from pathlib import Path

from companion.attitude_filter import ComplementaryAttitude
from companion.params import Param

POSE_REST, POSE_FIST, POSE_WAVE_IN, POSE_WAVE_OUT, POSE_SPREAD, POSE_DOUBLE_TAP, POSE_UNKNOWN = range(7)
POSE_NAMES = ("rest", "fist", "wave in", "wave out", "spread fingers", "double tap", "unknown")
EMG_CHANNELS = 8
STREAM = "armband"


@dataclass(frozen=True, slots=True)
class ArmbandSample:
    t: float
    q: tuple | None = None
    gyro: tuple | None = None
    accel: tuple | None = None
    emg: tuple = (0,) * EMG_CHANNELS
    pose: int = POSE_REST


# ------------------------------------------------------------------ records (files and datagrams)
# One record = one sample as a JSON object (docs/GESTURES.md "Data format"):
#   {"t": 0.02, "q": [w, x, y, z], "gyro": [3], "accel": [3], "emg": [8 ints], "pose": 0}
# t is required, then q or gyro + accel (or all three); emg defaults to zeros, pose to 0.
RECORD_FIELDS = ("t", "q", "gyro", "accel", "emg", "pose")
CSV_HEADER = ("t", "qw", "qx", "qy", "qz", "gx", "gy", "gz", "ax", "ay", "az",
              *(f"emg{i}" for i in range(EMG_CHANNELS)), "pose")
_CSV_GROUPS = (("q", CSV_HEADER[1:5]), ("gyro", CSV_HEADER[5:8]), ("accel", CSV_HEADER[8:11]),
               ("emg", CSV_HEADER[11:11 + EMG_CHANNELS]))
_DIGITS = 6  # decimals written for t, q, gyro and accel (us, 1e-6)
Q_NORM_TOLERANCE = 0.1  # a record's q must have norm 1 +/- this
Q_NORM_KEEP = 1e-5  # ... and is normalised when further than this from 1 (6 decimals stay within it, so
#                     reading a written record and writing it again gives the same digits)


def sample_to_record(s: ArmbandSample) -> dict:
    """The JSON record of one sample (absent q / gyro / accel left out; values rounded to 1e-6)."""
    record: dict = {"t": round(float(s.t), _DIGITS)}
    for name in ("q", "gyro", "accel"):
        value = getattr(s, name)
        if value is not None:
            record[name] = [round(float(c), _DIGITS) for c in value]
    record["emg"] = [int(e) for e in s.emg]
    record["pose"] = int(s.pose)
    return record


def _is_number(x) -> bool:
    """A finite JSON number; an integer too large for a float (JSON allows any) is not one."""
    if not isinstance(x, (int, float)) or isinstance(x, bool):
        return False
    try:
        return math.isfinite(x)
    except OverflowError:
        return False


def _vector(record: dict, name: str, n: int):
    value = record.get(name)
    if value is None:
        return None
    if not isinstance(value, (list, tuple)) or len(value) != n or not all(_is_number(c) for c in value):
        raise ValueError(f"{name} must be {n} finite numbers, got {value!r}")
    return tuple(float(c) for c in value)


def sample_from_record(record) -> ArmbandSample:
    """The sample of one JSON record; ValueError with a one-line reason for bad input."""
    if not isinstance(record, dict):
        raise ValueError(f"a record is a JSON object, got {type(record).__name__}")
    unknown = sorted(set(record) - set(RECORD_FIELDS))
    if unknown:
        raise ValueError(f"unknown field {unknown[0]!r} (fields: {', '.join(RECORD_FIELDS)})")
    if "t" not in record or record["t"] is None:
        raise ValueError("missing t (the sample time, s)")
    if not _is_number(record["t"]):
        raise ValueError(f"t must be a finite number, got {record['t']!r}")
    q = _vector(record, "q", 4)
    if q is not None:
        n = math.sqrt(sum(c * c for c in q))
        if abs(n - 1.0) > Q_NORM_TOLERANCE:
            raise ValueError(f"q must be a unit quaternion [w, x, y, z], its norm is {n:.3g}")
        if abs(n - 1.0) > Q_NORM_KEEP:
            q = tuple(c / n for c in q)
    gyro, accel = _vector(record, "gyro", 3), _vector(record, "accel", 3)
    if q is None and (gyro is None or accel is None):
        raise ValueError("neither q nor gyro + accel: a sample needs the attitude or the raw IMU")
    emg = record.get("emg")
    if emg is None:
        emg = (0,) * EMG_CHANNELS
    elif (not isinstance(emg, (list, tuple)) or len(emg) != EMG_CHANNELS
          or not all(isinstance(e, int) and not isinstance(e, bool) and -128 <= e <= 127 for e in emg)):
        raise ValueError(f"emg must be {EMG_CHANNELS} integers in -128..127, got {emg!r}")
    pose = record.get("pose", POSE_REST)
    if pose is None:
        pose = POSE_REST
    if not (isinstance(pose, int) and not isinstance(pose, bool) and POSE_REST <= pose <= POSE_UNKNOWN):
        raise ValueError(f"pose must be an integer 0..6 (Table 4.2), got {pose!r}")
    return ArmbandSample(t=float(record["t"]), q=q, gyro=gyro, accel=accel, emg=tuple(emg), pose=pose)


def encode_datagram(s: ArmbandSample) -> bytes:
    """One UDP datagram: the sample's JSON record, UTF-8, no newline."""
    return json.dumps(sample_to_record(s), separators=(",", ":")).encode()


MAX_NESTING = 8  # a record nests 2 deep; json.loads recurses once per level


def _check_nesting(text: str) -> None:
    """ValueError for JSON nested deeper than MAX_NESTING, before json.loads sees it: how deep
    json.loads goes is bounded only by sys.getrecursionlimit(), which others raise (hypothesis
    does while a test runs), so a hostile datagram's cost should not depend on it."""
    if text.count("[") + text.count("{") <= MAX_NESTING:  # too few brackets to nest deeper
        return
    depth = 0
    for char in text:  # brackets inside strings count too: only ever stricter
        if char in "[{":
            depth += 1
            if depth > MAX_NESTING:
                raise ValueError(f"not a JSON record: nested deeper than {MAX_NESTING}")
        elif char in "]}":
            depth -= 1


def decode_datagram(data: bytes) -> ArmbandSample:
    """The sample of one datagram; ValueError with a one-line reason."""
    try:
        text = data.decode("utf-8")
        _check_nesting(text)
        record = json.loads(text)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"not a JSON record: {exc}") from None
    return sample_from_record(record)


# ------------------------------------------------------------------ files
def _csv_cell_number(text: str, column: str):
    """A float cell, or an integer one for the emg and pose columns."""
    integer = column.startswith(("emg", "pose"))
    try:
        return int(text) if integer else float(text)
    except ValueError:
        raise ValueError(f"{column}: {text!r} is not {'an integer' if integer else 'a number'}") from None


def _csv_row_to_record(row: dict) -> dict:
    """A CSV row (header CSV_HEADER, empty cells where absent) as a JSON-style record."""
    record: dict = {}
    text = {k: (row.get(k) or "").strip() for k in CSV_HEADER}
    if text["t"]:
        record["t"] = _csv_cell_number(text["t"], "t")
    for name, columns in _CSV_GROUPS:
        cells = [text[c] for c in columns]
        if any(cells):
            if not all(cells):
                raise ValueError(f"{name}: columns {', '.join(columns)} must all be filled or all empty")
            record[name] = [_csv_cell_number(c, col) for c, col in zip(cells, columns)]
    if text["pose"]:
        record["pose"] = _csv_cell_number(text["pose"], "pose")
    return record


def _record_to_csv_row(record: dict) -> list[str]:
    cells = [repr(record["t"])]
    for name, columns in _CSV_GROUPS:
        value = record.get(name)
        cells += [repr(c) for c in value] if value is not None else [""] * len(columns)
    cells.append(str(record["pose"]))
    return cells


def _records(path: Path):
    """(line number, record dict) of a .jsonl / .json (one record a line) or .csv file."""
    suffix = path.suffix.lower()
    with path.open(newline="") as f:
        if suffix in (".jsonl", ".json"):
            for number, line in enumerate(f, 1):
                if line.strip():
                    try:
                        _check_nesting(line)
                        yield number, json.loads(line)
                    except json.JSONDecodeError as exc:
                        raise ValueError(f"{path}:{number}: not a JSON record: {exc.msg}") from None
                    except ValueError as exc:
                        raise ValueError(f"{path}:{number}: {exc}") from None
        elif suffix == ".csv":
            reader = csv.DictReader(f)
            missing = [c for c in CSV_HEADER if c not in (reader.fieldnames or ())]
            if missing:
                raise ValueError(f"{path}:1: missing column {missing[0]!r} (header: {','.join(CSV_HEADER)})")
            for row in reader:
                try:
                    yield reader.line_num, _csv_row_to_record(row)
                except ValueError as exc:
                    raise ValueError(f"{path}:{reader.line_num}: {exc}") from None
        else:
            raise ValueError(f"{path}: unknown armband file type {suffix!r} (expected .jsonl, .json or .csv)")


def load_samples(path) -> list[ArmbandSample]:
    """The samples of a recording (.jsonl / .json: one JSON record a line; .csv: CSV_HEADER);
    ValueError naming file:line for bad input, and for a t that does not increase."""
    path = Path(path)
    samples: list[ArmbandSample] = []
    try:
        for number, record in _records(path):
            try:
                sample = sample_from_record(record)
            except ValueError as exc:
                raise ValueError(f"{path}:{number}: {exc}") from None
            if samples and sample.t <= samples[-1].t:
                raise ValueError(f"{path}:{number}: t {sample.t:g} is not after the previous sample's "
                                 f"{samples[-1].t:g}")
            samples.append(sample)
    except OSError as exc:
        raise ValueError(f"{path}: cannot read: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise ValueError(f"{path}: not a text file") from None
    if not samples:
        raise ValueError(f"{path}: no samples")
    return samples


def save_samples(path, samples) -> Path:
    """Write a recording; the format from the suffix (.jsonl / .json or .csv)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".jsonl", ".json", ".csv"):
        raise ValueError(f"{path}: unknown armband file type {suffix!r} (expected .jsonl, .json or .csv)")
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        if suffix == ".csv":
            writer = csv.writer(f, lineterminator="\n")
            writer.writerow(CSV_HEADER)
            for s in samples:
                writer.writerow(_record_to_csv_row(sample_to_record(s)))
        else:
            for s in samples:
                f.write(json.dumps(sample_to_record(s), separators=(",", ":")) + "\n")
    return path


# ------------------------------------------------------------------ raw IMU -> attitude
ARMBAND_PARAMS = [
    Param("ARM_ACC_KP", 1.0, "1/s", "armband raw IMU: accelerometer (gravity) gain on the forearm's roll/pitch; "
          "chosen, not from the thesis", min=0.0, max=50.0),
    Param("ARM_ACC_GATE", 2.0, "m/s^2", "armband raw IMU: accelerometer trust 1 - abs(norm(a) - g)/gate, none "
          "beyond (an arm moving fast); 0: always trusted", min=0.0, max=20.0),
    Param("ARM_GYR_KI", 0.1, "1/s", "armband raw IMU: gyro bias integral gain (roll/pitch only: yaw has no "
          "reference and drifts); 0: no bias estimate", min=0.0, max=10.0),
]
_FILTER_FIXED = {"EST_ACC_RGATE": 0.0, "EST_VAID_KP": 0.0, "EST_VAID_WIN": 0.5, "EST_MAG_KP": 0.0,
                 "EST_MAG_DECL": 0.0, "EST_MOC_KP": 0.0, "EST_GYR_BMAX": 0.1}
_FILTER_FROM = {"EST_ACC_KP": "ARM_ACC_KP", "EST_ACC_GATE": "ARM_ACC_GATE", "EST_GYR_KI": "ARM_GYR_KI"}


class _FilterParams:
    """The complementary filter's EST_* names read from the live ARM_* parameters (a PARAM_SET acts
    at once); the aids an armband does not have (velocity, magnetometer, mocap) switched off."""

    def __init__(self, params):
        self.params = params

    def __getitem__(self, name: str) -> float:
        if name in _FILTER_FROM:
            return self.params[_FILTER_FROM[name]]
        return _FILTER_FIXED[name]


class ArmbandAttitude:
    """Fills q of raw-IMU samples (gyro + accel, no q) with companion/attitude_filter.py's
    complementary filter: roll and pitch from the accelerometer, yaw from the gyro alone, so the
    heading drifts (no magnetometer; the gesture law reads the arm relative to its neutral pose,
    and the custom pose re-captures it).  Samples that carry q pass unchanged.

        fill(sample) -> sample with q, or None while the filter has not aligned (the first still
        sample at about 1 g aligns it; heading 0 then)
    A sample whose t is not after the previous one starts a new stream: the filter aligns again.
    params: a mapping with ARM_ACC_KP, ARM_ACC_GATE, ARM_GYR_KI (default: ARMBAND_PARAMS' defaults).
    """

    def __init__(self, params=None):
        self.params = params if params is not None else {p.name: p.default for p in ARMBAND_PARAMS}
        self._filter = None
        self._t = None

    def fill(self, s: ArmbandSample) -> ArmbandSample | None:
        if s.q is not None:
            return s
        if self._filter is None or (self._t is not None and s.t <= self._t):
            self._filter = ComplementaryAttitude(_FilterParams(self.params))
        self._t = s.t
        self._filter.on_imu(s.t, s.accel, s.gyro)
        if not self._filter.ok:
            return None
        return replace(s, q=self._filter.q)
