"""
The vehicle-track parameter set (Table 1 of the paper) as a validated, frozen value type.

Field values are stored as Table 1 states them (e.g. ``4 k_zc`` for the whole vehicle's
secondary vertical stiffness), so a YAML file reads like the table. The equations of motion
use the per-element values (``k_zc`` etc.); :class:`VehicleTrackParameters` offers them as
properties so the conversion lives in one place.
"""

from dataclasses import asdict, dataclass, field, fields, replace
import math

from vt_dynamics.files import atomic_write
import yaml

#: Standard gravity [m/s^2], for the static wheel load.
STANDARD_GRAVITY_MPS2 = 9.80665


#: Damping may be given as the ratios (35) instead of the coefficients; the stiffness is kept.
DAMPING_RATIO_KEYS = {
    'primary_damping_ratio': 'primary_damping_bogie_ns_per_m',
    'secondary_damping_ratio': 'secondary_damping_vehicle_ns_per_m',
}


class ParameterError(ValueError):
    """A parameter value or parameter file is invalid; the message names field, value, range."""


def read_yaml(path, error, what):
    """
    Return the document of a YAML file; an unreadable or invalid one raises ``error``.

    ``what`` names the file in the message (``cannot read parameter file PATH: ...``).
    """
    try:
        with open(path, encoding='utf-8') as stream:
            return yaml.safe_load(stream)
    except OSError as exc:
        raise error(f'cannot read {what} {path}: {exc.strerror}') from None
    except yaml.YAMLError as exc:
        raise error(f'{path}: not valid YAML ({exc})'.replace('\n', ' ')) from None


@dataclass(frozen=True)
class _Range:
    """The valid values of a parameter: (minimum, maximum], or [minimum, maximum]."""

    minimum: float = 0.0
    minimum_inclusive: bool = False
    maximum: float = math.inf
    integer: bool = False


#: Most parameters: a positive number.
_POSITIVE = _Range()
#: Dampings: zero allowed.
_NON_NEGATIVE = _Range(minimum_inclusive=True)


def _spec(default, symbol, unit, description, valid=_POSITIVE):
    """Declare a dataclass field with the metadata that validation and ROS descriptors use."""
    return field(default=default, metadata={
        'symbol': symbol, 'unit': unit, 'description': description, 'minimum': valid.minimum,
        'minimum_inclusive': valid.minimum_inclusive, 'maximum': valid.maximum,
        'integer': valid.integer})


@dataclass(frozen=True)
class VehicleTrackParameters:
    """
    Parameters of the four-axle vehicle on an elastic track; defaults are Table 1.

    Geometry follows the paper: the carbody is a free-free Euler-Bernoulli beam of length L with
    the secondary suspension at ``L/2 +/- a_c``; the bogies carry their axles at ``+/- a_b``.
    Axle 1 leads (front bogie, front axle), axle 4 is the rear axle.
    """

    carbody_mass_kg: float = _spec(34320.0, 'm_c', 'kg', 'carbody mass')
    carbody_bending_stiffness_nm2: float = _spec(
        3.2e9, 'EI', 'N m^2', 'carbody bending stiffness (bending modulus)')
    carbody_length_m: float = _spec(26.4, 'L', 'm', 'carbody length')
    carbody_semi_wheelbase_m: float = _spec(
        9.5, 'a_c', 'm', 'half the distance between the bogie pivots (2a_c = 19 m)')
    carbody_gyration_radius_m: float = _spec(7.6, 'i_c', 'm', 'carbody pitch gyration radius')
    carbody_modal_damping_ratio: float = _spec(
        0.015, 'zeta_m', '1', 'modal damping ratio of the carbody bending modes',
        _Range(maximum=1.0))
    carbody_bending_modes: int = _spec(
        2, 'n_modes', '1', 'number of free-free bending modes kept (paper: 2)',
        _Range(minimum=1, minimum_inclusive=True, maximum=8, integer=True))
    secondary_stiffness_vehicle_n_per_m: float = _spec(
        2.4e6, '4k_zc', 'N/m', 'secondary vertical stiffness, whole vehicle (2k_zc per bogie)')
    secondary_damping_vehicle_ns_per_m: float = _spec(
        68.88e3, '4c_zc', 'N s/m', 'secondary vertical damping, whole vehicle')
    secondary_pitch_stiffness_bogie_nm_per_rad: float = _spec(
        1.6e6, '2k_thc', 'N m/rad', 'carbody-bogie rotational stiffness, per bogie')
    secondary_pitch_damping_bogie_nms_per_rad: float = _spec(
        2.87e3, '2c_thc', 'N m s/rad', 'carbody-bogie rotational damping, per bogie',
        _NON_NEGATIVE)
    bogie_mass_kg: float = _spec(3200.0, 'm_b', 'kg', 'bogie (suspended part) mass')
    bogie_gyration_radius_m: float = _spec(0.8, 'i_b', 'm', 'bogie pitch gyration radius')
    bogie_semi_wheelbase_m: float = _spec(
        1.28, 'a_b', 'm', 'half the bogie wheelbase (2a_b = 2.56 m)')
    primary_stiffness_bogie_n_per_m: float = _spec(
        4.4e6, '4k_zb', 'N/m', 'primary vertical stiffness, per bogie (2k_zb per axle)')
    primary_damping_bogie_ns_per_m: float = _spec(
        52.21e3, '4c_zb', 'N s/m', 'primary vertical damping, per bogie', _NON_NEGATIVE)
    wheelset_mass_kg: float = _spec(1686.0, 'm_w', 'kg', 'wheelset (axle) mass')
    track_mass_kg: float = _spec(180.0, 'm_r', 'kg', 'equivalent track mass, per axle')
    track_stiffness_axle_n_per_m: float = _spec(
        170e6, '2k_zr', 'N/m', 'track vertical stiffness, per axle')
    track_damping_axle_ns_per_m: float = _spec(
        52e3, '2c_zr', 'N s/m', 'track vertical damping, per axle', _NON_NEGATIVE)
    contact_stiffness_axle_n_per_m: float = _spec(
        3.0e9, '2k_H', 'N/m', 'linearised Hertzian contact stiffness, per axle (k_H per wheel)')

    def __post_init__(self):
        """Validate every field, then the geometric relations between fields."""
        for spec in fields(self):
            _check_field(spec, getattr(self, spec.name))
        a_c, a_b, length = (self.carbody_semi_wheelbase_m, self.bogie_semi_wheelbase_m,
                            self.carbody_length_m)
        if not a_b < a_c:
            raise ParameterError(
                f'bogie_semi_wheelbase_m = {a_b!r} must be smaller than '
                f'carbody_semi_wheelbase_m = {a_c!r} (the bogies would overlap)')
        if not a_c < length / 2.0:
            raise ParameterError(
                f'carbody_semi_wheelbase_m = {a_c!r} puts the suspension points outside the '
                f'carbody: it must be smaller than carbody_length_m / 2 = {length / 2.0!r}')

    # ---- per-element values used by the equations of motion ----
    @property
    def k_zc(self):
        """Secondary vertical stiffness of one of the four suspension units [N/m]."""
        return self.secondary_stiffness_vehicle_n_per_m / 4.0

    @property
    def c_zc(self):
        """Secondary vertical damping of one of the four units [N s/m]."""
        return self.secondary_damping_vehicle_ns_per_m / 4.0

    @property
    def k_thc(self):
        """Half of the carbody-bogie rotational stiffness of one bogie [N m/rad]."""
        return self.secondary_pitch_stiffness_bogie_nm_per_rad / 2.0

    @property
    def c_thc(self):
        """Half of the carbody-bogie rotational damping of one bogie [N m s/rad]."""
        return self.secondary_pitch_damping_bogie_nms_per_rad / 2.0

    @property
    def k_zb(self):
        """Primary vertical stiffness of one of the four units of a bogie [N/m]."""
        return self.primary_stiffness_bogie_n_per_m / 4.0

    @property
    def c_zb(self):
        """Primary vertical damping of one of the four units of a bogie [N s/m]."""
        return self.primary_damping_bogie_ns_per_m / 4.0

    @property
    def k_zr(self):
        """Track stiffness per rail (half of the per-axle value) [N/m]."""
        return self.track_stiffness_axle_n_per_m / 2.0

    @property
    def c_zr(self):
        """Track damping per rail [N s/m]."""
        return self.track_damping_axle_ns_per_m / 2.0

    @property
    def k_h(self):
        """Hertzian contact stiffness per wheel [N/m]."""
        return self.contact_stiffness_axle_n_per_m / 2.0

    @property
    def carbody_pitch_inertia_kgm2(self):
        """Carbody pitch moment of inertia J_c = m_c i_c^2 [kg m^2]."""
        return self.carbody_mass_kg * self.carbody_gyration_radius_m ** 2

    @property
    def bogie_pitch_inertia_kgm2(self):
        """Bogie pitch moment of inertia J_b = m_b i_b^2 [kg m^2]."""
        return self.bogie_mass_kg * self.bogie_gyration_radius_m ** 2

    @property
    def axle_offsets_m(self):
        """Longitudinal positions of axles 1..4 ahead of the carbody centre [m], shape (4,)."""
        a_c, a_b = self.carbody_semi_wheelbase_m, self.bogie_semi_wheelbase_m
        return (a_c + a_b, a_c - a_b, -a_c + a_b, -a_c - a_b)

    @property
    def axle_distances_behind_front_m(self):
        """Distance of axles 1..4 behind the leading axle [m]: (0, 2a_b, 2a_c, 2a_c + 2a_b)."""
        front = self.axle_offsets_m[0]
        return tuple(front - offset for offset in self.axle_offsets_m)

    @property
    def static_wheel_load_n(self):
        """Return the static vertical wheel load Q0 = g (m_c/8 + m_b/4 + m_w/2) [N]."""
        return STANDARD_GRAVITY_MPS2 * (
            self.carbody_mass_kg / 8.0 + self.bogie_mass_kg / 4.0 + self.wheelset_mass_kg / 2.0)

    # ---- damping ratios (35), both ways ----
    @property
    def primary_damping_ratio(self):
        """zeta_b = 4c_zb / (2 sqrt(4k_zb m_b)), eq. (35)."""
        return self.primary_damping_bogie_ns_per_m / (
            2.0 * math.sqrt(self.primary_stiffness_bogie_n_per_m * self.bogie_mass_kg))

    @property
    def secondary_damping_ratio(self):
        """zeta_c = 4c_zc / (2 sqrt(4k_zc m_c)), eq. (35)."""
        return self.secondary_damping_vehicle_ns_per_m / (
            2.0 * math.sqrt(self.secondary_stiffness_vehicle_n_per_m * self.carbody_mass_kg))

    def with_damping_ratios(self, primary=None, secondary=None):
        """
        Return a copy with the primary and/or secondary damping set from a ratio (35).

        The stiffnesses are kept; only the damping coefficients change, as in the paper's sweeps.
        """
        changes = {}
        if primary is not None:
            _check_ratio('primary_damping_ratio', primary)
            changes['primary_damping_bogie_ns_per_m'] = 2.0 * float(primary) * math.sqrt(
                self.primary_stiffness_bogie_n_per_m * self.bogie_mass_kg)
        if secondary is not None:
            _check_ratio('secondary_damping_ratio', secondary)
            changes['secondary_damping_vehicle_ns_per_m'] = 2.0 * float(secondary) * math.sqrt(
                self.secondary_stiffness_vehicle_n_per_m * self.carbody_mass_kg)
        return replace(self, **changes)

    def replace(self, **changes):
        """Return a validated copy with some fields changed."""
        unknown = sorted(set(changes) - {spec.name for spec in fields(self)})
        if unknown:
            raise ParameterError(f'unknown parameter(s) {unknown}; known: {field_names()}')
        return replace(self, **changes)

    def to_dict(self):
        """Return the fields as a plain dict (Table 1 quantities, SI units)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, values, source='parameters'):
        """
        Build a validated parameter set from a mapping; missing keys take Table 1 defaults.

        ``primary_damping_ratio`` / ``secondary_damping_ratio`` (35) may replace the damping
        coefficients (then the coefficient follows from the ratio and the stiffness).

        Raises
        ------
        ParameterError
            For unknown keys, wrong types, or invalid values (naming ``source``).

        """
        if not isinstance(values, dict):
            raise ParameterError(
                f'{source}: expected a mapping of parameter names to values, '
                f'got {type(values).__name__}')
        known = {spec.name: spec for spec in fields(cls)}
        unknown = sorted(set(values) - set(known) - set(DAMPING_RATIO_KEYS))
        if unknown:
            raise ParameterError(
                f'{source}: unknown parameter(s) {unknown}; known: '
                f'{sorted(known) + sorted(DAMPING_RATIO_KEYS)}')
        ratios = {}
        for ratio_key, coefficient_key in DAMPING_RATIO_KEYS.items():
            if ratio_key in values:
                if coefficient_key in values:
                    raise ParameterError(
                        f'{source}: give either {ratio_key} or {coefficient_key}, not both')
                ratios[ratio_key] = values[ratio_key]
        converted = {}
        for name, value in values.items():
            if name in DAMPING_RATIO_KEYS:
                continue
            spec = known[name]
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ParameterError(
                    f'{source}: {name} = {value!r} must be a number [{spec.metadata["unit"]}]')
            converted[name] = int(value) if spec.metadata['integer'] else float(value)
        try:
            built = cls(**converted)
            if ratios:
                built = built.with_damping_ratios(
                    primary=ratios.get('primary_damping_ratio'),
                    secondary=ratios.get('secondary_damping_ratio'))
            return built
        except ParameterError as exc:
            raise ParameterError(f'{source}: {exc}') from None

    @classmethod
    def from_yaml(cls, path):
        """
        Load a parameter file: a flat mapping, or one nested under ``vehicle_track``.

        A ROS parameter file (``<node>: ros__parameters: {...}``) is accepted too; keys that are
        not vehicle-track parameters are then ignored, because such a file also carries the
        node's own options.
        """
        document = read_yaml(path, ParameterError, 'parameter file')
        if document is None:
            document = {}
        if isinstance(document, dict) and 'vehicle_track' in document:
            document = document['vehicle_track']
        elif isinstance(document, dict) and document and all(
                isinstance(v, dict) and 'ros__parameters' in v for v in document.values()):
            merged = {}
            for node_section in document.values():
                merged.update(node_section['ros__parameters'] or {})
            known = set(field_names()) | set(DAMPING_RATIO_KEYS)
            document = {k: v for k, v in merged.items() if k in known}
        return cls.from_dict(document, source=str(path))

    def to_yaml(self, path):
        """Write the parameters as YAML (atomically: a partial file never replaces a good one)."""
        lines = ['# vt_dynamics vehicle-track parameters (SI units; symbols as in Table 1)',
                 'vehicle_track:']
        for spec in fields(self):
            meta = spec.metadata
            value = getattr(self, spec.name)
            lines.append(f'  # {meta["symbol"]} [{meta["unit"]}]: {meta["description"]}')
            lines.append(f'  {spec.name}: {value!r}')
        atomic_write(path, '\n'.join(lines) + '\n')


def field_names():
    """Names of all parameters, in declaration order."""
    return [spec.name for spec in fields(VehicleTrackParameters)]


def field_metadata(name):
    """Symbol, unit, description and range of one parameter (for ROS descriptors and docs)."""
    for spec in fields(VehicleTrackParameters):
        if spec.name == name:
            return dict(spec.metadata, default=spec.default)
    raise ParameterError(f'unknown parameter {name!r}; known: {field_names()}')


def _check_ratio(name, value):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(
            value) or not 0.0 < value < 5.0:
        raise ParameterError(f'{name} = {value!r} must be a finite number in (0, 5)')


def _check_field(spec, value):
    meta = spec.metadata
    name, unit = spec.name, meta['unit']
    if meta['integer']:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ParameterError(f'{name} = {value!r} must be an integer')
    elif isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f'{name} = {value!r} must be a number [{unit}]')
    if not math.isfinite(value):
        raise ParameterError(f'{name} = {value!r} must be finite [{unit}]')
    low, high = meta['minimum'], meta['maximum']
    too_low = value < low if meta['minimum_inclusive'] else value <= low
    if too_low or value > high:
        bracket = '[' if meta['minimum_inclusive'] else '('
        raise ParameterError(
            f'{name} = {value!r} is out of range: expected {bracket}{low!r}, {high!r}] [{unit}]')
