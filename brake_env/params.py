"""Parameters of the braking model: frozen, keyword-only dataclasses in SI units.

Every value of docs/physics.md section 12 is a default here; the values the paper does not give
(Winkler stiffness, irregularity wavelength, heights h1..h3, Kalker's c11) are documented defaults,
calibrated once (see ``docs/physics.md``). Each ``__post_init__`` validates and raises
``ValueError`` naming the field, its value and the allowed range.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = [
    "TrainParams",
    "TrackParams",
    "ContactParams",
    "AdhesionParams",
    "RailCondition",
    "Irregularity",
    "NumericsParams",
    "ActuatorParams",
    "Scenario",
    "DRY",
    "WET",
    "TRACK_MODELS",
]

TRACK_MODELS = ("mem", "rigid")
"""Track models of a braking run; the fixed-frame FEM track serves the moving-load verification."""


def _check_range(obj: Any, name: str, low: float, high: float = math.inf,
                 low_open: bool = False, high_open: bool = False) -> None:
    """Raise ValueError unless ``low <(=) obj.name <(=) high`` and finite."""
    value = getattr(obj, name)
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{type(obj).__name__}.{name} = {value!r}: must be a real number") from None
    lo_ok = x > low if low_open else x >= low
    hi_ok = x < high if high_open else x <= high
    if not (math.isfinite(x) and lo_ok and hi_ok):
        lb = "(" if low_open else "["
        hb = ")" if high_open or math.isinf(high) else "]"
        raise ValueError(
            f"{type(obj).__name__}.{name} = {value!r} is outside the allowed range {lb}{low}, {high}{hb}"
        )


def _positive(obj: Any, *names: str) -> None:
    for n in names:
        _check_range(obj, n, 0.0, low_open=True)


@dataclass(frozen=True, kw_only=True)
class TrainParams:
    """Half train, docs/physics.md section 12 (symbols as in the paper; SI units).

    Masses in kg, inertias in kg m^2, stiffnesses in N/m, dampings in N s/m, lengths in m.
    Davis resistance ``Fr = M (c0 + cv v + ca v^2)`` with c0 in N/kg, cv in N s/(m kg),
    ca in N s^2/(m^2 kg). ``h1``: car centre of mass above the car-bogie coupling; ``h2``: coupling
    above the bogie's centre of mass; ``h3``: bogie centre of mass above the wheelset coupling (axle).
    """

    mc: float = 23.4e3
    mb: float = 1.52e3
    mw: float = 0.89e3
    Jc: float = 1040e3
    Jb: float = 1.965e3
    Jw: float = 92.126
    ks: float = 265e3
    kp: float = 590e3
    cs: float = 45.1e3
    cp: float = 19.6e3
    l1: float = 8.75
    l2: float = 1.25
    Rw: float = 0.46
    h1: float = 0.85    # calibrated on the paper's Table 3 (docs/physics.md); the paper gives no value
    h2: float = 0.25    # calibrated
    h3: float = 0.30    # calibrated
    c0: float = 1176e-5
    cv: float = 77.616e-5
    ca: float = 1.6e-5
    g: float = 9.81

    def __post_init__(self) -> None:
        _positive(self, "mc", "mb", "mw", "Jc", "Jb", "Jw", "ks", "kp", "l1", "l2", "Rw", "g")
        for n in ("cs", "cp", "c0", "cv", "ca"):
            _check_range(self, n, 0.0)
        for n in ("h1", "h2", "h3"):
            _check_range(self, n, -5.0, 5.0)
        if self.l2 >= self.l1:
            raise ValueError(f"TrainParams.l2 = {self.l2!r} must be below l1 = {self.l1!r} (bogies may not overlap)")

    @property
    def total_mass(self) -> float:
        """M = mc + 2 mb + 4 mw (kg)."""
        return self.mc + 2 * self.mb + 4 * self.mw

    @property
    def static_wheel_load(self) -> float:
        """Static contact force per wheel, M g / 4 (N)."""
        return self.total_mass * self.g / 4.0

    @property
    def wheel_offsets(self) -> tuple[float, float, float, float]:
        """Positions r of wheels 1..4 relative to the car's centre of mass (m, forward positive)."""
        a, b = self.l1, self.l2
        return (a + b, a - b, -a + b, -a - b)

    @property
    def effective_mass(self) -> float:
        """M + 4 Jw / Rw^2: the mass a rolling train decelerates with (kg)."""
        return self.total_mass + 4 * self.Jw / self.Rw**2


@dataclass(frozen=True, kw_only=True)
class TrackParams:
    """Rail (UIC 60) on a damped two-parameter foundation, docs/physics.md sections 5 and 12.

    ``bending_stiffness`` EI (N m^2), ``rail_mass`` m (kg/m), ``shear_stiffness`` ksm (N),
    ``winkler_stiffness`` k (N/m^2), ``damping_ratio`` xi at w1 = sqrt(k/m) and
    w2 = ``damping_frequency_ratio`` * w1 (Rayleigh damping).
    """

    bending_stiffness: float = 6.12e6
    rail_mass: float = 60.34
    shear_stiffness: float = 8.1e6
    winkler_stiffness: float = 5.0e7
    damping_ratio: float = 0.1
    damping_frequency_ratio: float = 10.0

    def __post_init__(self) -> None:
        _positive(self, "bending_stiffness", "rail_mass", "winkler_stiffness")
        _check_range(self, "shear_stiffness", 0.0)
        _check_range(self, "damping_ratio", 0.0, 2.0)
        _check_range(self, "damping_frequency_ratio", 1.0, 1000.0, low_open=True)

    @property
    def rayleigh(self) -> tuple[float, float]:
        """(a0, a1) with C = a0 M + a1 K at rest."""
        w1 = math.sqrt(self.winkler_stiffness / self.rail_mass)
        w2 = self.damping_frequency_ratio * w1
        xi = self.damping_ratio
        return 2 * xi * w1 * w2 / (w1 + w2), 2 * xi / (w1 + w2)

    @property
    def foundation_damping(self) -> tuple[float, float, float]:
        """(alpha, phi, lam): viscous (N s/m^2), internal (s) and shear-layer (N s) damping."""
        a0, a1 = self.rayleigh
        return a0 * self.rail_mass + a1 * self.winkler_stiffness, a1, a1 * self.shear_stiffness

    @property
    def critical_speed(self) -> float:
        """v_cr = sqrt((2 sqrt(k EI) + ksm) / m) (m/s)."""
        return math.sqrt((2 * math.sqrt(self.winkler_stiffness * self.bending_stiffness)
                          + self.shear_stiffness) / self.rail_mass)


@dataclass(frozen=True, kw_only=True)
class ContactParams:
    """Wheel-rail contact material and geometry (Hertz normal contact, contact ellipse).

    ``kalker_c11``: Kalker's linear creep coefficient; the default 4.9 is the calibrated value
    (docs/physics.md), ``None`` takes it from Kalker's table for the ellipse's b/a and nu
    (docs/physics.md section 13; 4.62 here).
    """

    youngs_modulus: float = 2.1e11
    poisson_ratio: float = 0.3
    railhead_radius: float = 0.30
    kalker_c11: float | None = 4.9   # calibrated on Table 3; Kalker's table gives 4.62 (None: use the table)

    def __post_init__(self) -> None:
        _positive(self, "youngs_modulus", "railhead_radius")
        _check_range(self, "poisson_ratio", 0.0, 0.5)
        if self.kalker_c11 is not None:
            _check_range(self, "kalker_c11", 0.5, 50.0)

    @property
    def shear_modulus(self) -> float:
        return self.youngs_modulus / (2 * (1 + self.poisson_ratio))


@dataclass(frozen=True, kw_only=True)
class AdhesionParams:
    """Polach's adhesion parameters (Wear 258 (2005) 992), docs/physics.md section 3.

    kA, kS: reduction factors of the creep stiffness in the adhesion and slip areas;
    mu0: maximum friction coefficient; A: ratio of friction at infinite slip velocity to mu0;
    B: exponential decrease of friction with slip velocity (s/m).
    """

    kA: float
    kS: float
    mu0: float
    A: float
    B: float
    name: str = "custom"

    def __post_init__(self) -> None:
        _check_range(self, "kA", 0.0, 10.0, low_open=True)
        _check_range(self, "kS", 0.0, 10.0, low_open=True)
        _check_range(self, "mu0", 0.0, 2.0, low_open=True)
        _check_range(self, "A", 0.0, 1.0)
        _check_range(self, "B", 0.0, 100.0)

    def as_row(self) -> tuple[float, float, float, float, float]:
        return (self.kA, self.kS, self.mu0, self.A, self.B)


DRY = AdhesionParams(kA=1.00, kS=0.40, mu0=0.55, A=0.40, B=0.60, name="dry")
WET = AdhesionParams(kA=0.30, kS=0.10, mu0=0.30, A=0.40, B=0.20, name="wet")
# contaminated rail of the low-adhesion WSP tests (EN 15595): Polach's wet curve shape with mu0 = 0.10, whose
# peak adhesion is 0.072-0.092 between 90 and 5 m/s at the static load (docs/physics.md, "The low-adhesion rail")
LOW = AdhesionParams(kA=0.30, kS=0.10, mu0=0.10, A=0.40, B=0.20, name="low")
# the same shape at mu0 = 0.06: peak adhesion 0.046-0.056 between 90 and 5 m/s, the bottom of that band (docs/physics.md)
VERY_LOW = AdhesionParams(kA=0.30, kS=0.10, mu0=0.06, A=0.40, B=0.20, name="very_low")
_PRESETS = {"dry": DRY, "wet": WET, "low": LOW, "very_low": VERY_LOW}


@dataclass(frozen=True, kw_only=True)
class RailCondition:
    """Adhesion along the track: stretches of Polach parameter sets by fixed-frame position.

    ``stretches[k] = (start_m, AdhesionParams)``, sorted by start; the first applies from
    minus infinity, stretch k from its start to the next one's. The fixed-frame origin x = 0 is
    the car body's centre of mass at t = 0 (wheel 1 starts at x = l1 + l2).
    """

    stretches: tuple[tuple[float, AdhesionParams], ...]

    def __post_init__(self) -> None:
        if not self.stretches:
            raise ValueError("RailCondition.stretches = (): at least one stretch is required")
        prev = -math.inf
        for i, item in enumerate(self.stretches):
            if len(item) != 2 or not isinstance(item[1], AdhesionParams):
                raise ValueError(f"RailCondition.stretches[{i}] = {item!r}: must be (start_m, AdhesionParams)")
            start = float(item[0]) if i else -math.inf
            if i and (not math.isfinite(start) or start <= prev):
                raise ValueError(
                    f"RailCondition.stretches[{i}] start = {item[0]!r}: starts must be finite and increasing")
            prev = start

    @classmethod
    def uniform(cls, adhesion: AdhesionParams | str) -> "RailCondition":
        return cls(stretches=((-math.inf, as_adhesion(adhesion)),))

    @classmethod
    def change(cls, before: AdhesionParams | str, after: AdhesionParams | str, at_m: float,
               until_m: float | None = None) -> "RailCondition":
        """``before`` up to ``at_m``, then ``after`` (up to ``until_m``, then ``before`` again)."""
        st = [(-math.inf, as_adhesion(before)), (float(at_m), as_adhesion(after))]
        if until_m is not None:
            st.append((float(until_m), as_adhesion(before)))
        return cls(stretches=tuple(st))

    @property
    def label(self) -> str:
        names = [a.name for _, a in self.stretches]
        return names[0] if len(names) == 1 else "->".join(names)

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(starts (n,), table (n, 5)) for the kernels; starts[0] = -inf."""
        starts = np.array([-np.inf] + [float(s) for s, _ in self.stretches[1:]], dtype=np.float64)
        table = np.array([a.as_row() for _, a in self.stretches], dtype=np.float64)
        return starts, table


def as_adhesion(value: AdhesionParams | str) -> AdhesionParams:
    if isinstance(value, AdhesionParams):
        return value
    if isinstance(value, str) and value in _PRESETS:
        return _PRESETS[value]
    raise ValueError(f"rail = {value!r}: must be one of {sorted(_PRESETS)} or an AdhesionParams")


def as_rail_condition(value: RailCondition | AdhesionParams | str) -> RailCondition:
    if isinstance(value, RailCondition):
        return value
    return RailCondition.uniform(as_adhesion(value))


@dataclass(frozen=True, kw_only=True, eq=False)
class Irregularity:
    """Vertical railhead irregularity along the fixed track coordinate (m, upward positive).

    A periodic sampled profile: ``profile_m[j]`` at ``x = j * spacing_m``, repeating with period
    ``len(profile_m) * spacing_m``; the kernels interpolate it with a C1 cubic (Catmull-Rom).
    Use :meth:`sinusoid` (the paper's ``at sin(2 pi x / lt)``), :meth:`smooth` or
    :meth:`sampled` (any measured or generated profile).
    """

    profile_m: np.ndarray
    spacing_m: float
    amplitude_m: float = 0.0
    wavelength_m: float = 0.0
    kind: str = "sampled"

    def __post_init__(self) -> None:
        p = np.ascontiguousarray(np.asarray(self.profile_m, dtype=np.float64))
        if p.ndim != 1 or p.size < 4:
            raise ValueError(f"Irregularity.profile_m has shape {p.shape}: must be 1-D with at least 4 samples")
        if not np.all(np.isfinite(p)):
            raise ValueError("Irregularity.profile_m contains NaN or infinite values: must be finite")
        if np.max(np.abs(p)) > 0.05:
            raise ValueError(f"Irregularity.profile_m peak {np.max(np.abs(p))!r} m is outside [0, 0.05] m")
        p.setflags(write=False)
        object.__setattr__(self, "profile_m", p)
        _check_range(self, "spacing_m", 0.0, 10.0, low_open=True)

    @classmethod
    def sinusoid(cls, amplitude_m: float = 1.5e-3, wavelength_m: float = 3.0,
                 samples_per_wavelength: int = 256) -> "Irregularity":
        if not (math.isfinite(amplitude_m) and 0.0 <= amplitude_m <= 0.05):
            raise ValueError(f"irregularity_amplitude_m = {amplitude_m!r} is outside the allowed range [0, 0.05] m")
        if not (math.isfinite(wavelength_m) and 0.05 <= wavelength_m <= 1000.0):
            raise ValueError(f"irregularity_wavelength_m = {wavelength_m!r} is outside the allowed range [0.05, 1000] m")
        n = int(samples_per_wavelength)
        x = np.arange(n) / n
        return cls(profile_m=amplitude_m * np.sin(2 * np.pi * x), spacing_m=wavelength_m / n,
                   amplitude_m=amplitude_m, wavelength_m=wavelength_m, kind="sinusoid")

    @classmethod
    def random(cls, rng: np.random.Generator, level: str = "low", length_m: float = 4096.0,
               spacing_m: float = 0.125, wavelength_band_m: tuple[float, float] = (1.0, 120.0)) -> "Irregularity":
        """A random vertical profile drawn from the German high-speed track spectrum.

        One-sided PSD ``S(W) = Av Wc^2 / ((W^2 + Wr^2)(W^2 + Wc^2))`` (m^2 / (rad/m)), W in rad/m,
        with ``Wc = 0.8246``, ``Wr = 0.0206`` rad/m and ``Av = 4.032e-7`` ("low" interference) or
        ``1.080e-6`` m rad ("high"), as commonly tabulated for ballasted high-speed track. Random
        phases, harmonics of the profile length within the wavelength band (so the profile is
        periodic); rms about 2.6 mm ("low") over 1-120 m. All randomness from ``rng``.
        """
        levels = {"low": 4.032e-7, "high": 1.080e-6}
        if level not in levels:
            raise ValueError(f"irregularity level = {level!r}: must be one of {sorted(levels)}")
        lo, hi = (float(x) for x in wavelength_band_m)
        if not (2 * spacing_m <= lo < hi <= length_m):
            raise ValueError(f"wavelength_band_m = {wavelength_band_m!r} must lie within "
                             f"[2 x spacing_m, length_m] = [{2 * spacing_m}, {length_m}] m")
        n = int(round(length_m / spacing_m))
        n += n % 2
        d_omega = 2 * np.pi / (n * spacing_m)
        k = np.arange(n // 2 + 1)
        omega = k * d_omega
        av, wc, wr = levels[level], 0.8246, 0.0206
        psd = av * wc**2 / ((omega**2 + wr**2) * (omega**2 + wc**2))
        band = (omega >= 2 * np.pi / hi) & (omega <= 2 * np.pi / lo)
        amp = np.where(band, np.sqrt(2.0 * psd * d_omega), 0.0)
        phase = rng.uniform(0.0, 2 * np.pi, size=k.size)
        profile = np.fft.irfft(0.5 * n * amp * np.exp(1j * phase), n=n)
        return cls(profile_m=profile, spacing_m=n * spacing_m / n, kind=f"random-{level}")

    @classmethod
    def smooth(cls) -> "Irregularity":
        return cls(profile_m=np.zeros(4), spacing_m=1.0, kind="smooth")

    @classmethod
    def sampled(cls, profile_m: np.ndarray, spacing_m: float) -> "Irregularity":
        return cls(profile_m=profile_m, spacing_m=spacing_m, kind="sampled")

    @property
    def period_m(self) -> float:
        return self.profile_m.size * self.spacing_m

    def __call__(self, x_m: np.ndarray | float) -> np.ndarray:
        """Profile at fixed-frame positions x (m), the same interpolation as the kernels."""
        from .kernels import irregularity_at
        x = np.atleast_1d(np.asarray(x_m, dtype=np.float64))
        return np.array([irregularity_at(xi, self.profile_m, self.spacing_m) for xi in x])

    def __eq__(self, other: object) -> bool:
        return (isinstance(other, Irregularity) and self.spacing_m == other.spacing_m
                and self.kind == other.kind and np.array_equal(self.profile_m, other.profile_m))

    def __hash__(self) -> int:
        return hash((self.kind, self.spacing_m, self.profile_m.tobytes()))


@dataclass(frozen=True, kw_only=True)
class ActuatorParams:
    """The brake actuator between the commanded and the applied torque.

    ``actuator_time_constant_s``: first-order lag (0: the paper's instant torque; an
    electro-pneumatic brake is about 0.1 s); ``actuator_rate_limit_nm_per_s``: largest rate of
    change of the applied torque (0: none). Both act at every time step inside the kernel.
    """

    actuator_time_constant_s: float = 0.0
    actuator_rate_limit_nm_per_s: float = 0.0

    def __post_init__(self) -> None:
        _check_range(self, "actuator_time_constant_s", 0.0, 10.0)
        _check_range(self, "actuator_rate_limit_nm_per_s", 0.0)


@dataclass(frozen=True, kw_only=True)
class NumericsParams:
    """Time integration, mesh and run control.

    time_step_s: Newmark step; fine_element_m / coarse_element_m: MEM element sizes over the
    wheel zone (|r| <= fine_zone_half_length_m) and outside; mesh_length_m: MEM truncated length;
    speed_refactor_tolerance_mps: the speed-dependent track matrices are rebuilt and refactorised
    when v has moved by more than this since the last factorisation (0: every step);
    creep_regularisation_speed_mps: creep c = (v - Rw w) / max(v, this);
    stop_speed_mps: the run ends when v falls below this (the remaining stop is extrapolated at
    the last deceleration); lock_cutoff_speed_mps / sliding_min_duration_s: a wheel *slides* once a
    lock has lasted sliding_min_duration_s with the train above the cut-off speed (its onset is the
    lock time; docs/physics.md section 4); max_duration_s: hard limit of a braking run;
    output_interval_s: sampling of the returned time series; control_interval_s: how often a
    controller is called; contact_tolerance_n / max_iterations: the coupled contact solve.
    fem_length_m / fem_end_length_m: the fixed-frame FEM verification track.
    """

    time_step_s: float = 2.0e-4
    fine_element_m: float = 0.25
    coarse_element_m: float = 1.0
    mesh_length_m: float = 68.5
    fine_zone_half_length_m: float = 12.0
    speed_refactor_tolerance_mps: float = 0.5
    creep_regularisation_speed_mps: float = 0.1
    stop_speed_mps: float = 0.01
    lock_cutoff_speed_mps: float = 3.0
    sliding_min_duration_s: float = 0.1
    max_duration_s: float = 600.0
    run_in_s: float = 1.0
    output_interval_s: float = 0.01
    control_interval_s: float = 0.01
    contact_tolerance_n: float = 1e-6
    max_iterations: int = 30
    creep_allowance: float = 0.1
    fem_length_m: float = 1278.5
    fem_end_length_m: float = 25.0

    def __post_init__(self) -> None:
        _check_range(self, "time_step_s", 1e-6, 2e-3)   # measured: docs/physics.md, "Time step"
        _check_range(self, "fine_element_m", 0.01, 2.0)
        _check_range(self, "coarse_element_m", 0.01, 10.0)
        _check_range(self, "mesh_length_m", 10.0, 2000.0)
        _check_range(self, "fine_zone_half_length_m", 0.5, 1000.0)
        _check_range(self, "speed_refactor_tolerance_mps", 0.0, 10.0)
        _check_range(self, "creep_regularisation_speed_mps", 1e-4, 5.0)
        _check_range(self, "stop_speed_mps", 1e-5, 1.0)
        _check_range(self, "lock_cutoff_speed_mps", 0.0, 50.0)
        _check_range(self, "sliding_min_duration_s", 0.0, 60.0)
        _check_range(self, "max_duration_s", 0.0, 1e5, low_open=True)
        _check_range(self, "run_in_s", 0.0, 60.0)
        _check_range(self, "output_interval_s", self.time_step_s, 10.0)
        _check_range(self, "control_interval_s", self.time_step_s, 10.0)
        _check_range(self, "contact_tolerance_n", 1e-12, 1e3, low_open=True)
        _check_range(self, "max_iterations", 2, 1000)
        _check_range(self, "creep_allowance", 0.0, 1.0)
        _check_range(self, "fem_length_m", 50.0, 1e5)
        _check_range(self, "fem_end_length_m", 0.0, 1e3)
        for name in ("output_interval_s", "control_interval_s"):
            value = getattr(self, name)
            k = round(value / self.time_step_s)
            if abs(k * self.time_step_s - value) > 1e-9 * value:
                raise ValueError(f"NumericsParams.{name} = {value!r} is not a whole number of time steps "
                                 f"(time_step_s = {self.time_step_s!r}): use a multiple such as {max(k, 1) * self.time_step_s:g}")
        if self.fine_zone_half_length_m * 2 >= self.mesh_length_m:
            raise ValueError(
                f"NumericsParams.fine_zone_half_length_m = {self.fine_zone_half_length_m!r} must be below "
                f"mesh_length_m / 2 = {self.mesh_length_m / 2!r}")

    def steps(self, duration_s: float) -> int:
        """Number of time steps in a duration (rounded; durations are multiples of the step)."""
        return max(1, int(round(duration_s / self.time_step_s)))


@dataclass(frozen=True, kw_only=True)
class Scenario:
    """One braking case: what the train meets and how it is solved."""

    initial_speed_mps: float = 70.0
    rail: RailCondition = field(default_factory=lambda: RailCondition.uniform(DRY))
    irregularity: Irregularity = field(default_factory=Irregularity.sinusoid)
    track_model: str = "mem"
    train: TrainParams = field(default_factory=TrainParams)
    track: TrackParams = field(default_factory=TrackParams)
    contact: ContactParams = field(default_factory=ContactParams)
    numerics: NumericsParams = field(default_factory=NumericsParams)
    actuator: ActuatorParams = field(default_factory=ActuatorParams)

    def __post_init__(self) -> None:
        _check_range(self, "initial_speed_mps", 0.0, 150.0, low_open=True)
        if self.track_model not in TRACK_MODELS:
            raise ValueError(f"Scenario.track_model = {self.track_model!r}: must be one of {TRACK_MODELS}")
        if self.initial_speed_mps >= 0.8 * self.track.critical_speed:
            raise ValueError(
                f"Scenario.initial_speed_mps = {self.initial_speed_mps!r} must be below 0.8 x the track's "
                f"critical speed ({0.8 * self.track.critical_speed:.1f} m/s)")
        for name, cls in (("rail", RailCondition), ("irregularity", Irregularity), ("train", TrainParams),
                          ("track", TrackParams), ("contact", ContactParams), ("numerics", NumericsParams),
                          ("actuator", ActuatorParams)):
            if not isinstance(getattr(self, name), cls):
                raise ValueError(f"Scenario.{name} = {getattr(self, name)!r}: must be a {cls.__name__}")

    def replace(self, **changes: Any) -> "Scenario":
        return dataclasses.replace(self, **changes)
