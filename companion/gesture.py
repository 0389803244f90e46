"""Arm-gesture reference shaping (thesis §4.1, docs/thesis.md S5): from armband samples to the
attitude reference q_R, the lock state, the EMG custom pose and the loop sequences. Pure: no I/O,
no clock (the sample times are the only time).

    law = GestureLaw(GestureParams.from_params(prm), heading=psi0)
    out = law.update(sample)          # an ArmbandSample (companion/armband.py) with q filled in
    law.lose()                        # the stream went silent or the band was taken off: lock
    out.q_r, out.phi_r, out.theta_r, out.psi_r, out.locked, out.f3, out.loops, ...

The coherent readings ([P]) are the defaults; each literal one is a switch of GestureParams:
    shape_literal  (4.4)-(4.5), (4.14)-(4.15), (4.18)-(4.19) one-sided as printed   S5 item 2
    lim_literal    theta_lim = phi_lim = 15 deg, the text's value                   S5 item 1
    lock_literal   (4.17) as printed: l = 0 while worn                             S5 item 6
    yaw_literal    (4.20) as printed: hold psi_M(t - 1), the arm's last yaw         S5 item 7
    seq_literal    (4.13) read as coherently as it can be, Table 4.1's "otherwise" S5 item 5

Signs (companion/armband.py): hand down is +theta_M (the vehicle pitches nose down), the wrist
turned clockwise seen from the elbow is +phi_M (the vehicle banks right). "Up" in (4.12) and
Table 4.1 is the hand raised, a negative theta_M: f_G1 is evaluated on -theta_M so that +1 is up.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from companion.armband import POSE_DOUBLE_TAP, POSE_UNKNOWN
from companion.params import Param
from companion.quat import conj, euler_zyx, from_euler_zyx, mul, normalize
from companion.reference import make_continuous

LITERAL_LIMIT = math.radians(15.0)  # S5 item 1: the text's theta_lim = phi_lim = 15 deg

# sequence states (telemetry GST_SEQ)
SEQ_IDLE, SEQ_WAIT, SEQ_GESTURE, SEQ_DONE, SEQ_FAILED = range(5)
SEQ_WORDS = ("idle", "waiting (L_t1)", "gesture (L_t2)", "recognised", "failed")
RHO_UNASSIGNED = 99  # rho of a pattern Table 4.1 does not list (coherent reading)

PARAMS = [
    Param("GST_THETA_MAX", 15.0, "deg", "gesture: largest pitch reference theta_max (4.4); chosen: the 15 deg "
          "the plots saturate at (S5 item 1)", min=0.5, max=45.0, thesis="Fig. 4.13"),
    Param("GST_PHI_MAX", 15.0, "deg", "gesture: largest roll reference phi_max (4.5); chosen as theta_max",
          min=0.5, max=45.0, thesis="Fig. 4.12"),
    Param("GST_THETA_LIM", 60.0, "deg", "gesture: arm pitch beyond which the reference is zero (4.14), the "
          "drop-arm cut-off", min=1.0, max=90.0, thesis="Fig. 4.7"),
    Param("GST_PHI_LIM", 60.0, "deg", "gesture: arm roll beyond which the reference is zero (4.15)", min=1.0,
          max=90.0, thesis="Fig. 4.7"),
    Param("GST_S_THETA", 0.8, "1/rad^2", "gesture: pitch sensitivity S_theta of theta_R = S theta_M^3 (rad); "
          "(4.7) needs theta_max < S_theta < 1; chosen", min=0.01, max=0.999),
    Param("GST_S_PHI", 0.8, "1/rad^2", "gesture: roll sensitivity S_phi (4.5); (4.7) needs phi_max < S_phi < 1; "
          "chosen", min=0.01, max=0.999),
    Param("GST_EMG_B", 300.0, "", "gesture: custom-pose threshold b on sigma_EMG = sum |EMG_i| (4.9); chosen "
          "(rest sums < 64, a firm grip > 480)", min=1.0, max=8 * 128.0),
    Param("GST_EMG_C", 20, "samples", "gesture: custom-pose window c (4.10); chosen (0.4 s at 50 Hz)", min=1,
          max=500, integer=True),
    Param("GST_EMG_D", 0.7, "", "gesture: fraction d of the c samples above b that triggers the pose (4.11); "
          "chosen", min=0.01, max=0.99),
    Param("GST_B_THETA", 20.0, "deg", "gesture: half-width b_thetaM of the neutral band of the loop gestures "
          "(4.12); chosen", min=1.0, max=80.0),
    Param("GST_LT1", 1500.0, "ms", "gesture: after a double tap, time L_t1 to begin the loop gesture; chosen",
          min=100.0, max=10000.0),
    Param("GST_LT2", 2000.0, "ms", "gesture: time L_t2 added to finish it once begun; chosen", min=100.0,
          max=10000.0),
    Param("GST_SEQ_END", 500.0, "ms", "gesture: the arm back at neutral this long after a third gesture ends "
          "the sequence (a fourth makes it ambiguous); chosen", min=0.0, max=5000.0),
    Param("GST_SHAPE_LIT", 0, "", "gesture: 1: the one-sided printed shaping (4.4)-(4.5) (negative angles "
          "unbounded, S5 item 2); 0: symmetric", min=0, max=1, integer=True),
    Param("GST_LIM_LIT", 0, "", "gesture: 1: theta_lim = phi_lim = 15 deg as the text says (S5 item 1); 0: "
          "GST_THETA_LIM, GST_PHI_LIM", min=0, max=1, integer=True),
    Param("GST_LOCK_LIT", 0, "", "gesture: 1: the printed l(t) of (4.17) (inverted, S5 item 6); 0: locked "
          "until a double tap, locked again by pose 6 or data loss", min=0, max=1, integer=True),
    Param("GST_YAW_LIT", 0, "", "gesture: 1: locked, hold psi_M(t-1) as (4.20) prints (S5 item 7); 0: hold "
          "the last reference psi_R", min=0, max=1, integer=True),
    Param("GST_SEQ_LIT", 0, "", "gesture: 1: loops from rho of (4.13) and Table 4.1 as printed (S5 item 5); "
          "0: the gesture pattern matched against Table 4.1, a failed one hovers", min=0, max=1, integer=True),
]


@dataclass(frozen=True)
class GestureParams:
    """The law's parameters in SI units (rad, s); `from_params` reads the GST_* parameters."""
    theta_max: float = math.radians(15.0)
    phi_max: float = math.radians(15.0)
    theta_lim: float = math.radians(60.0)
    phi_lim: float = math.radians(60.0)
    s_theta: float = 0.8
    s_phi: float = 0.8
    emg_b: float = 300.0
    emg_c: int = 20
    emg_d: float = 0.7
    b_theta: float = math.radians(20.0)
    lt1: float = 1.5
    lt2: float = 2.0
    seq_end: float = 0.5
    shape_literal: bool = False
    lim_literal: bool = False
    lock_literal: bool = False
    yaw_literal: bool = False
    seq_literal: bool = False

    def __post_init__(self):
        for name, a_max, s in (("GST_THETA_MAX", self.theta_max, self.s_theta), ("GST_PHI_MAX", self.phi_max,
                                                                               self.s_phi)):
            axis = name[4:-4]
            if not 0.0 < s < 1.0:  # (4.7): S < 1
                raise ValueError(f"GST_S_{axis} = {s:g} breaks (4.7): it must lie in (0, 1)")
            if (a_max / s) ** (1.0 / 3.0) >= 1.0:  # (4.7): (a_max/S)^(1/3) < 1, i.e. S > a_max (rad)
                raise ValueError(f"GST_S_{axis} = {s:g} breaks (4.7): with {name} = {math.degrees(a_max):g} deg "
                                 f"it must exceed {a_max:.4f} (the limit in rad)")

    @classmethod
    def from_params(cls, prm) -> "GestureParams":
        rad = math.radians
        return cls(theta_max=rad(prm["GST_THETA_MAX"]), phi_max=rad(prm["GST_PHI_MAX"]),
                   theta_lim=rad(prm["GST_THETA_LIM"]), phi_lim=rad(prm["GST_PHI_LIM"]),
                   s_theta=prm["GST_S_THETA"], s_phi=prm["GST_S_PHI"], emg_b=prm["GST_EMG_B"],
                   emg_c=int(prm["GST_EMG_C"]), emg_d=prm["GST_EMG_D"], b_theta=rad(prm["GST_B_THETA"]),
                   lt1=prm["GST_LT1"] / 1000.0, lt2=prm["GST_LT2"] / 1000.0,
                   seq_end=prm["GST_SEQ_END"] / 1000.0,
                   shape_literal=bool(prm["GST_SHAPE_LIT"]), lim_literal=bool(prm["GST_LIM_LIT"]),
                   lock_literal=bool(prm["GST_LOCK_LIT"]), yaw_literal=bool(prm["GST_YAW_LIT"]),
                   seq_literal=bool(prm["GST_SEQ_LIT"]))

    def limits(self) -> tuple[float, float]:
        """(theta_lim, phi_lim) in rad under the chosen reading of S5 item 1."""
        if self.lim_literal:
            return LITERAL_LIMIT, LITERAL_LIMIT
        return self.theta_lim, self.phi_lim


def shape(angle: float, s: float, a_max: float, a_lim: float, lock: float = 1.0, literal: bool = False) -> float:
    """The reference angle of one axis for an arm angle (rad): (4.4)/(4.5), with the cut-off
    (4.14)/(4.15) and the lock gating (4.18)/(4.19)."""
    knee = (a_max / s) ** (1.0 / 3.0)  # where S a^3 reaches a_max
    if literal:  # as printed: every negative angle falls in the first branch (S5 item 2)
        if angle <= knee:
            return lock * s * angle ** 3  # (4.18) first branch
        if angle <= a_lim:
            return lock * a_max  # (4.18) second branch
        return 0.0  # (4.18) third branch: the drop-arm cut-off
    if abs(angle) > a_lim:
        return 0.0  # (4.14)/(4.15) third branch, both signs
    return lock * math.copysign(min(s * abs(angle) ** 3, a_max), angle)  # (4.4)/(4.5) made odd (S5 item 2)


def arm_angles(q_m0, q) -> tuple[float, float, float]:
    """(phi_M, theta_M, psi_M) of the forearm relative to its neutral pose: (3.51) applied to
    q_M0* (x) q ([P], docs/thesis.md S5); q_M0 is (4.1), q the sample's (4.2)."""
    return euler_zyx(normalize(mul(conj(q_m0), q)))


def wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


class Lock:
    """l(t) of (4.17). Coherent ([P], S5 item 6): l = 0 (locked) at the start; pose 5 while locked
    sets l = 1; pose 6 or data loss sets l = 0; otherwise l holds. Literal: l(t0) = 0 if the first
    pose is 5 else 1; then l = 0 while the pose is not 6, l = l(t0) while it is 6."""

    def __init__(self, literal: bool = False):
        self.literal = literal
        self.l0: int | None = None
        self.l = 0

    def update(self, pose: int) -> int:
        if self.literal:
            if self.l0 is None:
                self.l0 = 0 if pose == POSE_DOUBLE_TAP else 1  # (4.17) l(t0)
            self.l = self.l0 if pose == POSE_UNKNOWN else 0  # (4.17) l(t)
            return self.l
        if pose == POSE_UNKNOWN:
            self.l = 0
        elif pose == POSE_DOUBLE_TAP and self.l == 0:
            self.l = 1
        return self.l

    def lose(self) -> None:
        """The stream went silent (GST_TIMEOUT): locked in both readings (the text: data stopped)."""
        self.l = 0


class GripDetector:
    """The EMG custom pose (4.8)-(4.11): f3 > 0 when at least d c of the last c samples have
    sigma_EMG above b. [P] the window holds c samples (the text's "c number of samples"; the printed
    sum from 0 to c has c + 1 terms, S5 item 4), and f3 = 0 at equality is "not triggered"."""

    def __init__(self, b: float, c: int, d: float):
        self.b, self.c, self.d = b, c, d
        self.f1s: deque[float] = deque(maxlen=c)
        self.sigma = 0.0
        self.f3 = -1

    def update(self, emg) -> int:
        self.sigma = float(sum(abs(int(e)) for e in emg))  # (4.8)
        f1 = (1.0 + _sign(self.sigma - self.b)) / 2.0  # (4.9)
        self.f1s.append(f1)
        f2 = sum(self.f1s)  # (4.10)
        self.f3 = int(_sign(f2 - self.d * self.c))  # (4.11)
        return self.f3


def f_g1(theta_m: float, b: float) -> int:
    """(4.12) on the elevation -theta_M: +1 the hand raised ("up") past b, -1 lowered past b, 0 between."""
    e = -theta_m
    return int((1 + _sign(e - b)) / 2 - (1 - _sign(e + b)) / 2)


def rho_literal(episodes: list[int]) -> int:
    """(4.13) read as coherently as it can be (S5 item 5): t_0..t_2 the first three entries into a
    non-zero region, t_-1 the neutral before them: rho = sum_i f_G1(t_i) + f_G1(t_{i-1})."""
    e = (list(episodes[:3]) + [0, 0, 0])[:3]
    before = [0] + e[:2]
    return sum(a + b for a, b in zip(e, before))


def table_4_1(rho: int, literal: bool) -> int:
    """Loops for rho (Table 4.1): 0 -> 1, 2 -> 2, -2 -> 3; otherwise 1 as printed (literal), or 0:
    keep hovering, as the text says of a failed sequence ([P])."""
    loops = {0: 1, 2: 2, -2: 3}.get(rho)
    if loops is not None:
        return loops
    return 1 if literal else 0


class SequenceClassifier:
    """The loop command of §4.1.3: a double tap opens L_t1; a gesture begun inside it gets L_t2 more.
    [P] (S5 item 5) the ordered non-zero f_G1 episodes are matched against Table 4.1: none in L_t1
    -> rho 0 (one loop); exactly up, down, up -> rho 2 (two); down, up, down -> rho -2 (three); any
    other pattern, or one unfinished at L_t1 + L_t2 -> failed (hover). The sequence ends when the
    arm has been back in the neutral band for `end` s after a third episode (or at L_t1 + L_t2)."""

    def __init__(self, b: float, lt1: float, lt2: float, literal: bool = False, end: float = 0.5):
        self.b, self.lt1, self.lt2, self.literal, self.end = b, lt1, lt2, literal, end
        self.neutral_since = 0.0
        self.state = SEQ_IDLE
        self.t_tap = 0.0
        self.episodes: list[int] = []
        self.region = 0
        self.rho = 0

    def tap(self, t: float) -> None:
        """A double tap while unlocked: (re)open the window."""
        self.state, self.t_tap, self.episodes, self.region, self.rho = SEQ_WAIT, t, [], 0, 0

    def update(self, t: float, theta_m: float) -> int:
        """Loops asked for at this sample (0: none yet, or failed: see `state`)."""
        if self.state not in (SEQ_WAIT, SEQ_GESTURE):
            return 0
        f = f_g1(theta_m, self.b)  # (4.12)
        if f != 0 and f != self.region:
            self.episodes.append(f)
            if self.state == SEQ_WAIT:
                self.state = SEQ_GESTURE
        if f == 0 and self.region != 0:
            self.neutral_since = t
        self.region = f
        if self.state == SEQ_WAIT and t - self.t_tap > self.lt1:
            return self._decide([])  # nothing begun in L_t1: rho = 0
        complete = len(self.episodes) >= 3 and f == 0 and t - self.neutral_since >= self.end
        if complete or len(self.episodes) > 3 or t - self.t_tap > self.lt1 + self.lt2:
            return self._decide(self.episodes)
        return 0

    def _decide(self, episodes: list[int]) -> int:
        if self.literal:
            self.rho = rho_literal(episodes)  # (4.13)
        else:
            patterns = {(): 0, (1, -1, 1): 2, (-1, 1, -1): -2}
            self.rho = patterns.get(tuple(episodes), RHO_UNASSIGNED)
        loops = table_4_1(self.rho, self.literal)
        self.state = SEQ_DONE if loops else SEQ_FAILED
        return loops


@dataclass
class GestureOutput:
    """One sample's result (angles in rad; psi_r is the vehicle's heading reference)."""
    phi_m: float = 0.0
    theta_m: float = 0.0
    psi_m: float = 0.0
    phi_r: float = 0.0
    theta_r: float = 0.0
    psi_r: float = 0.0
    q_r: tuple = (1.0, 0.0, 0.0, 0.0)
    locked: bool = True
    sigma: float = 0.0
    f3: int = -1
    regripped: bool = False  # the custom pose fired at this sample: q_M0 re-captured
    unlocked: bool = False  # the lock opened at this sample
    seq_state: int = SEQ_IDLE
    rho: int = 0
    loops: int = 0  # loops asked for at this sample (0: none)
    failed: bool = False  # a sequence failed at this sample (hover)


class GestureLaw:
    """Samples in, references out: §4.1 from (4.1) to (4.20); the override (4.21) is the mode's."""

    def __init__(self, params: GestureParams, heading: float = 0.0):
        self.p = params
        self.lock = Lock(params.lock_literal)
        self.grip = GripDetector(params.emg_b, params.emg_c, params.emg_d)
        self.sequence = SequenceClassifier(params.b_theta, params.lt1, params.lt2, params.seq_literal,
                                           params.seq_end)
        self.q_m0 = None
        self.base = heading  # the vehicle heading matching the neutral pose's psi_M = 0
        self.psi_m = 0.0  # continuous through full turns
        self.psi_r = heading
        self.q_r = from_euler_zyx(0.0, 0.0, heading)
        self.out = GestureOutput(psi_r=heading, q_r=self.q_r)
        self._last_pose = -1

    def set_params(self, params: GestureParams) -> None:
        """New parameter values, keeping the state (lock, neutral, sequence)."""
        self.p = params
        self.lock.literal = params.lock_literal
        g = self.grip
        if (g.b, g.c, g.d) != (params.emg_b, params.emg_c, params.emg_d):
            self.grip = GripDetector(params.emg_b, params.emg_c, params.emg_d)
        s = self.sequence
        s.b, s.lt1, s.lt2, s.literal, s.end = (params.b_theta, params.lt1, params.lt2, params.seq_literal,
                                                params.seq_end)

    def capture(self, q) -> None:
        """q_M0 := q (4.1): the arm's pose now is neutral; the heading held stays where it is."""
        self.q_m0 = normalize(tuple(q))
        self.base = self.psi_r
        self.psi_m = 0.0

    def set_heading(self, psi: float) -> None:
        """The vehicle now heads psi (an override turned it): the arm's yaw steers on from there."""
        self.base += psi - self.psi_r
        self.psi_r = psi
        self.out.psi_r = psi

    def lose(self) -> GestureOutput:
        """No data (GST_TIMEOUT) or band off: locked, level, the heading held."""
        self.lock.lose()
        if self.sequence.state in (SEQ_WAIT, SEQ_GESTURE):  # a sequence under way is dropped
            self.sequence.state = SEQ_IDLE
        return self._emit(0.0, 0.0, self.psi_r, self.out.phi_m, self.out.theta_m, self.out.psi_m,
                          locked=True)

    def update(self, sample) -> GestureOutput:
        p = self.p
        was = self.lock.l
        l = self.lock.update(int(sample.pose))
        unlocked = was == 0 and l == 1
        f3 = self.grip.update(sample.emg)
        regripped = False
        if sample.q is None:
            phi_m = theta_m = 0.0
            psi_m = self.psi_m
        else:
            if self.q_m0 is None or unlocked or (f3 > 0 and self.out.f3 <= 0):
                regripped = self.q_m0 is not None and not unlocked
                self.capture(sample.q)
            phi_m, theta_m, psi_wrapped = arm_angles(self.q_m0, sample.q)
            psi_prev = self.psi_m
            psi_m = psi_prev + wrap(psi_wrapped - psi_prev)  # unwrapped: many full turns (Fig. 4.14)
        theta_lim, phi_lim = p.limits()
        theta_r = shape(theta_m, p.s_theta, p.theta_max, theta_lim, l, p.shape_literal)  # (4.18)
        phi_r = shape(phi_m, p.s_phi, p.phi_max, phi_lim, l, p.shape_literal)  # (4.19)
        if l:
            psi_r = self.base + psi_m  # (4.6)/(4.16): psi_R = psi_M, about the heading at capture
        elif p.yaw_literal:
            psi_r = self.base + self.psi_m  # (4.20) as printed: psi_M(t - 1), the arm's previous yaw
        else:
            psi_r = self.psi_r  # [P] (4.20): the last reference psi_R(t - 1) held
        self.psi_m = psi_m
        loops, failed = 0, False
        tapped = sample.pose == POSE_DOUBLE_TAP and self._last_pose != POSE_DOUBLE_TAP
        self._last_pose = int(sample.pose)
        if l and tapped and not unlocked:
            self.sequence.tap(sample.t)
        if l:
            before = self.sequence.state
            loops = self.sequence.update(sample.t, theta_m)
            failed = before in (SEQ_WAIT, SEQ_GESTURE) and self.sequence.state == SEQ_FAILED
        out = self._emit(phi_r, theta_r, psi_r, phi_m, theta_m, psi_m, locked=not l)
        out.f3, out.sigma, out.regripped, out.unlocked = f3, self.grip.sigma, regripped, unlocked
        out.loops, out.failed = loops, failed
        return out

    def _emit(self, phi_r, theta_r, psi_r, phi_m, theta_m, psi_m, locked: bool) -> GestureOutput:
        self.psi_r = psi_r
        self.q_r = make_continuous(from_euler_zyx(phi_r, theta_r, psi_r), self.q_r)  # (4.3), no sign jump
        self.out = GestureOutput(phi_m, theta_m, psi_m, phi_r, theta_r, psi_r, self.q_r, locked,
                                 self.grip.sigma, self.grip.f3, seq_state=self.sequence.state,
                                 rho=self.sequence.rho)
        return self.out


def _sign(x: float) -> float:
    return (x > 0.0) - (x < 0.0)
