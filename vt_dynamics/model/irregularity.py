"""
Vertical track irregularity profiles eta(x): ORE synthesis, isolated defects, CSV I/O.

Synthesis (random phase, deterministic amplitude). The profile is a finite Fourier sum

    z(x) = sum_k a_k cos(Omega_k x + phi_k),   Omega_k = 2 pi k / L_period,

over the integers k whose wavenumber lies in the wavelength band (3-100 m by default), with the
phases phi_k uniform on [0, 2 pi) from ``numpy.random.default_rng(seed)`` and the amplitudes
fixed by the ORE PSD (36) of :mod:`vt_dynamics.model.ore`: each component carries the variance
of its own cell of the wavenumber axis,

    a_k^2 / 2 = (1/pi) * integral of S(Omega) dOmega over the cell of Omega_k,

the cells being the midpoints between neighbouring components, clipped to the band. Inside the
band this is ``a_k = sqrt(2 S(Omega_k) dOmega / pi)`` to O(dOmega^2); integrating over the
cell instead of sampling S makes the sum of the cell variances equal the closed-form band
variance (:func:`vt_dynamics.model.ore.ore_band_variance`) to round-off, so the spectrum of
every realisation is exact and a time-domain run converges to the frequency-domain sigma
without the scatter of random amplitudes. The profile is periodic with period L_period, which
defaults to the profile length so the components are orthogonal over the profile.
"""

from dataclasses import dataclass
import math

import numpy as np

from vt_dynamics.checks import require_positive
from vt_dynamics.files import atomic_output
from vt_dynamics.model.ore import DEFAULT_WAVELENGTH_BAND_M
from vt_dynamics.model.ore import ore_band_variance
from vt_dynamics.model.ore import track_level
# Kept importable from here, where it lived before it had its own module.
from vt_dynamics.model.speed_schedule import SpeedSchedule  # noqa: F401

#: Number of (point x component) products evaluated at once, to bound memory [-].
_EVALUATION_CHUNK_ELEMENTS = 1 << 21
#: Samples per block of the uniform-grid chirp-z path; small blocks keep the chirp phases,
#: which grow with the square of the index, accurate to round-off [-].
_UNIFORM_BLOCK_SAMPLES = 1024
#: From this many points on, :meth:`OreProfile.evaluate` uses Horner's rule [-].
_HORNER_MIN_POINTS = 64


class ProfileError(ValueError):
    """A profile file or profile argument that cannot be used."""


@dataclass(frozen=True)
class OreProfile:
    """
    A synthesised irregularity profile: a finite cosine sum, periodic in ``period_m``.

    Attributes
    ----------
    period_m : float
        Period L_period of the profile [m]; the wavenumbers are 2 pi k / L_period.
    harmonics : numpy.ndarray
        The integers k, shape (n_components,), increasing.
    wavenumbers_rad_per_m : numpy.ndarray
        Omega_k [rad/m], shape (n_components,).
    amplitudes_m : numpy.ndarray
        a_k [m], shape (n_components,).
    phases_rad : numpy.ndarray
        phi_k [rad], shape (n_components,).

    """

    period_m: float
    harmonics: np.ndarray
    wavenumbers_rad_per_m: np.ndarray
    amplitudes_m: np.ndarray
    phases_rad: np.ndarray

    @property
    def variance_m2(self):
        """Exact variance of the profile over one period, sum a_k^2 / 2 [m^2]."""
        return math.fsum(np.square(self.amplitudes_m) / 2.0)

    @property
    def sigma_m(self):
        """Exact standard deviation of the profile over one period [m]."""
        return math.sqrt(self.variance_m2)

    def evaluate(self, chainage_m):
        """
        Evaluate z(x) exactly at arbitrary chainages.

        Cost is O(n_points * n_components), in chunks that bound memory; prefer
        :meth:`sample_uniform` for long uniform grids.

        Parameters
        ----------
        chainage_m : array_like
            Chainages x [m], any shape, finite.

        Returns
        -------
        numpy.ndarray
            z(x) [m], same shape as ``chainage_m``.

        """
        chainage = np.asarray(chainage_m, dtype=float)
        if not np.all(np.isfinite(chainage)):
            raise ProfileError('chainage_m must be finite')
        flat = chainage.ravel()
        # The sum is periodic: reducing x first keeps Omega_k * x small, so the phase keeps
        # its absolute accuracy far from the origin.
        reduced = np.mod(flat, self.period_m)
        if flat.size == 0 or self.harmonics.size == 0:
            return np.zeros(chainage.shape)
        if flat.size >= _HORNER_MIN_POINTS:
            return self._evaluate_horner(reduced).reshape(chainage.shape)
        result = np.empty_like(flat)
        chunk = max(1, _EVALUATION_CHUNK_ELEMENTS // max(1, self.harmonics.size))
        for begin in range(0, flat.size, chunk):
            x = reduced[begin:begin + chunk, np.newaxis]
            phase = x * self.wavenumbers_rad_per_m + self.phases_rad
            result[begin:begin + chunk] = np.cos(phase) @ self.amplitudes_m
        return result.reshape(chainage.shape)

    def _evaluate_horner(self, reduced_m):
        # The wavenumbers are equally spaced, so z(x) = Re[e^{i Omega_0 x} P(w)] with the
        # polynomial P(w) = sum_j c_j w^j in w = e^{i 2 pi x / L_period}; Horner's rule needs
        # one complex multiply-add per component and point instead of one cosine, and is
        # backward stable on the unit circle.
        offsets = self.harmonics - self.harmonics[0]
        coefficients = np.zeros(int(offsets[-1]) + 1, dtype=complex)
        coefficients[offsets] = self.amplitudes_m * np.exp(1j * self.phases_rad)
        w = np.exp(1j * (2.0 * math.pi / self.period_m) * reduced_m)
        accumulator = np.full(reduced_m.shape, coefficients[-1])
        for coefficient in coefficients[-2::-1]:
            accumulator *= w
            accumulator += coefficient
        return np.real(accumulator * np.exp(1j * self.wavenumbers_rad_per_m[0] * reduced_m))

    def sample_uniform(self, spacing_m, length_m, start_m=0.0):
        """
        Sample z(x) on the grid x_n = start_m + n * spacing_m, 0 <= x_n - start_m < length_m.

        Exact (to round-off) and fast: when L_period is an integer multiple of the spacing, one
        period is an inverse real FFT, tiled; otherwise blocks of the grid are evaluated by the
        chirp-z transform (the components are equally spaced in wavenumber).

        Parameters
        ----------
        spacing_m : float
            Grid spacing [m], > 0.
        length_m : float
            Length of the sampled stretch [m], > 0.
        start_m : float
            Chainage of the first sample [m].

        Returns
        -------
        tuple of numpy.ndarray
            (chainage_m, z_m), each shape (n_samples,), n_samples = ceil(length_m / spacing_m).

        """
        spacing = require_positive('spacing_m', spacing_m, 'm')
        length = require_positive('length_m', length_m, 'm')
        start = float(start_m)
        if not math.isfinite(start):
            raise ProfileError(f'start_m = {start_m!r} must be finite [m]')
        n_samples = max(1, int(math.ceil(length / spacing - 1e-9)))
        index = np.arange(n_samples)
        chainage = start + index * spacing
        if self.harmonics.size == 0:
            return chainage, np.zeros(n_samples)
        samples_per_period = self.period_m / spacing
        n_period = int(round(samples_per_period))
        if (abs(samples_per_period - n_period) <= 1e-9 * samples_per_period
                and 2 * int(self.harmonics[-1]) < n_period):
            z = self._irfft_period(spacing, n_period, start)
            z = np.resize(z, n_samples)
        else:
            z = self._chirp_z_blocks(spacing, n_samples, start)
        return chainage, z

    def _complex_coefficients(self, origin_m):
        origin = math.fmod(origin_m, self.period_m)
        return self.amplitudes_m * np.exp(
            1j * (self.wavenumbers_rad_per_m * origin + self.phases_rad))

    def _irfft_period(self, spacing_m, n_period, origin_m):
        spectrum = np.zeros(n_period // 2 + 1, dtype=complex)
        # irfft(X)[n] = (1/N) * sum over the full spectrum; a component of one-sided
        # amplitude a contributes a cos(.) when X[k] = N a e^{i phi} / 2.
        spectrum[self.harmonics] = 0.5 * n_period * self._complex_coefficients(origin_m)
        return np.fft.irfft(spectrum, n_period)

    def _chirp_z_blocks(self, spacing_m, n_samples, start_m):
        k_first = int(self.harmonics[0])
        n_bins = int(self.harmonics[-1]) - k_first + 1
        offsets = self.harmonics - k_first
        step_rad = 2.0 * math.pi * spacing_m / self.period_m
        block = min(_UNIFORM_BLOCK_SAMPLES, n_samples)
        # scipy defines the contour as z_m = a * w**(-m), so w = e^{+i step} gives e^{+i j step m}.
        # Deferred: scipy.signal takes seconds to import, paid by every node start.
        from scipy.signal import CZT
        transform = CZT(n_bins, block, w=np.exp(1j * step_rad), a=1.0)
        carrier_step = self.wavenumbers_rad_per_m[0] * spacing_m
        carrier = np.exp(1j * carrier_step * np.arange(block))
        z = np.empty(n_samples)
        coefficients = np.zeros(n_bins, dtype=complex)
        for begin in range(0, n_samples, block):
            coefficients[offsets] = self._complex_coefficients(start_m + begin * spacing_m)
            values = np.real(carrier * transform(coefficients))
            stop = min(n_samples, begin + block)
            z[begin:stop] = values[:stop - begin]
        return z


def synthesise_ore_profile(length_m, track='low', wavelength_band_m=DEFAULT_WAVELENGTH_BAND_M,
                           seed=0, period_m=None):
    """
    Synthesise an ORE irregularity profile (random phases, PSD-exact amplitudes).

    Parameters
    ----------
    length_m : float
        Length of track the profile is meant for [m], > 0.
    track : str or float
        ORE level: ``'low'``, ``'high'`` or A [m rad] (see :func:`ore.track_level`).
    wavelength_band_m : tuple of float
        (shortest, longest) wavelength kept [m], 0 < shortest < longest.
    seed : int
        Seed of ``numpy.random.default_rng`` for the phases; same seed, same profile.
    period_m : float, optional
        L_period [m], >= ``length_m`` (default ``length_m``): the profile repeats after it.

    Returns
    -------
    OreProfile
        The profile; its :attr:`OreProfile.variance_m2` equals the closed-form band variance.

    Raises
    ------
    ValueError
        For a bad length, period, band or track level, or a band with no component.

    """
    length = require_positive('length_m', length_m, 'm')
    period = length if period_m is None else require_positive('period_m', period_m, 'm')
    if period < length:
        raise ProfileError(f'period_m = {period_m!r} must be >= length_m = {length_m!r} [m]')
    lam_min, lam_max = (float(v) for v in wavelength_band_m)
    if not 0.0 < lam_min < lam_max:
        raise ProfileError(
            f'wavelength_band_m = {wavelength_band_m!r} must satisfy 0 < min < max [m]')
    a_level = track_level(track)
    step = 2.0 * math.pi / period
    omega_lo, omega_hi = 2.0 * math.pi / lam_max, 2.0 * math.pi / lam_min
    k_lo = max(1, int(math.ceil(omega_lo / step - 1e-12)))
    k_hi = int(math.floor(omega_hi / step + 1e-12))
    if k_hi < k_lo:
        raise ProfileError(
            f'no component of period {period!r} m lies in the band {wavelength_band_m!r} m; '
            'use a longer period_m')
    harmonics = np.arange(k_lo, k_hi + 1)
    wavenumbers = harmonics * step
    edges = np.empty(harmonics.size + 1)
    edges[1:-1] = 0.5 * (wavenumbers[:-1] + wavenumbers[1:])
    edges[0], edges[-1] = omega_lo, omega_hi
    cell_variance = np.array([
        ore_band_variance(a_level, (2.0 * math.pi / hi, 2.0 * math.pi / lo))
        for lo, hi in zip(edges[:-1], edges[1:])])
    amplitudes = np.sqrt(2.0 * cell_variance)
    phases = np.random.default_rng(seed).uniform(0.0, 2.0 * math.pi, harmonics.size)
    for array in (harmonics, wavenumbers, amplitudes, phases):
        array.flags.writeable = False
    return OreProfile(period_m=period, harmonics=harmonics, wavenumbers_rad_per_m=wavenumbers,
                      amplitudes_m=amplitudes, phases_rad=phases)


def cosine_dip(chainage_m, centre_m, length_m, depth_m):
    """
    Vertical profile of an isolated cosine dip (a local rail depression).

    z(x) = -depth/2 * (1 - cos(2 pi (x - x0) / length)) for |x - centre| <= length/2, with
    x0 = centre - length/2, and zero outside; value and slope are zero at both ends (C1).

    Parameters
    ----------
    chainage_m : array_like
        Chainages x [m], any shape.
    centre_m : float
        Chainage of the deepest point [m].
    length_m : float
        Length of the dip [m], > 0.
    depth_m : float
        Depth of the dip [m], >= 0 (a dip lowers the rail: z <= 0).

    Returns
    -------
    numpy.ndarray
        z(x) [m], same shape as ``chainage_m``.

    """
    centre = float(centre_m)
    if not math.isfinite(centre):
        raise ProfileError(f'centre_m = {centre_m!r} must be finite [m]')
    length = require_positive('length_m', length_m, 'm')
    depth = float(depth_m)
    if not math.isfinite(depth) or depth < 0.0:
        raise ProfileError(f'depth_m = {depth_m!r} must be a finite number >= 0 [m]')
    x = np.asarray(chainage_m, dtype=float)
    offset = x - (centre - 0.5 * length)
    inside = np.abs(x - centre) <= 0.5 * length
    shape = -0.5 * depth * (1.0 - np.cos(2.0 * math.pi * offset / length))
    return np.where(inside, shape, 0.0)


def read_profile_csv(path):
    """
    Read a profile file of ``chainage_m,z_m`` rows (optional header line of those names).

    Returns
    -------
    tuple of numpy.ndarray
        (chainage_m [m], z_m [m]), each shape (n_rows,), chainage strictly increasing.

    Raises
    ------
    ProfileError
        Naming the file and line, for a wrong column count, a non-numeric or non-finite
        value, fewer than 2 rows, or a chainage that does not strictly increase.
    OSError
        If the file cannot be read.

    """
    chainage, height = [], []
    with open(path, 'r', encoding='utf-8') as stream:
        for line_number, line in enumerate(stream, start=1):
            text = line.strip()
            if not text:
                continue
            fields = [field.strip() for field in text.split(',')]
            if line_number == 1 and fields == ['chainage_m', 'z_m']:
                continue
            if len(fields) != 2:
                raise ProfileError(
                    f'{path}:{line_number}: expected 2 comma-separated columns '
                    f'(chainage_m,z_m), got {len(fields)}: {text!r}')
            try:
                x_value, z_value = float(fields[0]), float(fields[1])
            except ValueError:
                raise ProfileError(
                    f'{path}:{line_number}: non-numeric value in {text!r}') from None
            if not (math.isfinite(x_value) and math.isfinite(z_value)):
                raise ProfileError(f'{path}:{line_number}: non-finite value in {text!r}')
            if chainage and x_value <= chainage[-1]:
                raise ProfileError(
                    f'{path}:{line_number}: chainage {x_value!r} m does not increase '
                    f'(previous {chainage[-1]!r} m)')
            chainage.append(x_value)
            height.append(z_value)
    if len(chainage) < 2:
        raise ProfileError(f'{path}: a profile needs at least 2 rows, found {len(chainage)}')
    return np.array(chainage), np.array(height)


def write_profile_csv(path, chainage_m, z_m):
    """
    Write a profile as ``chainage_m,z_m`` CSV, atomically (temporary file, then rename).

    Parameters
    ----------
    path : str or os.PathLike
        Output file.
    chainage_m, z_m : array_like
        Chainage [m] and vertical irregularity [m], shape (n,), n >= 2, finite,
        chainage strictly increasing.

    """
    chainage = np.asarray(chainage_m, dtype=float)
    height = np.asarray(z_m, dtype=float)
    if chainage.ndim != 1 or chainage.shape != height.shape or chainage.size < 2:
        raise ProfileError(
            f'chainage_m and z_m must be 1-D of equal length >= 2, got shapes '
            f'{chainage.shape} and {height.shape}')
    if not (np.all(np.isfinite(chainage)) and np.all(np.isfinite(height))):
        raise ProfileError('chainage_m and z_m must be finite')
    if not np.all(np.diff(chainage) > 0.0):
        raise ProfileError('chainage_m must be strictly increasing')
    with atomic_output(path) as stream:
        stream.write('chainage_m,z_m\n')
        # repr-precision floats so a round trip is exact.
        stream.writelines(f'{x!r},{z!r}\n' for x, z in zip(chainage.tolist(), height.tolist()))
