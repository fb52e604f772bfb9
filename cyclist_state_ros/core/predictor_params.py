"""The collision_predictor's parameters: one table of names, ranges and meanings.

Names are dotted ROS parameter names (nested keys in config/collision_predictor.param.yaml); each
maps onto a field of the core dataclasses. The node declares them from this table (with the
ranges as descriptors); the evaluation reads the same YAML, so both run with the same values.
"""
from __future__ import annotations

from dataclasses import dataclass, fields, replace
from pathlib import Path

from cyclist_state_ros.core.collision import CollisionParams
from cyclist_state_ros.core.cyclist_association import PairingParams, TrackLifeParams
from cyclist_state_ros.core.ego import EgoVehicle
from cyclist_state_ros.core.tracking import FILTERS, FilterParams, TrackerParams
from cyclist_state_ros.core.wheel_geometry import WheelGeometryParams

DEFAULT_PARAM_FILE = (Path(__file__).resolve().parents[2] / 'config'
                      / 'collision_predictor.param.yaml')


@dataclass(frozen=True)
class ParamSpec:
    name: str       # dotted ROS parameter name
    group: str      # which dataclass: geometry pairing life filter tracker collision ego
    field: str
    low: float | None
    high: float | None
    description: str


_GROUPS = {'geometry': WheelGeometryParams, 'pairing': PairingParams, 'life': TrackLifeParams,
           'filter': FilterParams, 'tracker': TrackerParams, 'collision': CollisionParams,
           'ego': EgoVehicle}


def _p(group: str, field: str, low: float | None, high: float | None,
       description: str) -> ParamSpec:
    name = f'{group}.{field}' if group != 'tracker' else f'tracking.{field}'
    return ParamSpec(name, group, field, low, high, description)


PARAMETERS: list[ParamSpec] = [
    _p('geometry', 'wheel_diameter_min', 0.3, 1.0, 'tyre outer diameter prior, lower end (m)'),
    _p('geometry', 'wheel_diameter_max', 0.3, 1.0, 'tyre outer diameter prior, upper end (m)'),
    _p('geometry', 'ellipse_noise_px', 0.1, 10.0, 'std of each fitted ellipse parameter (px)'),
    _p('geometry', 'box_ellipse_noise_frac', 0.01, 1.0,
       "std of a detection box's inscribed ellipse's parameters (support 0; no lean cue), "
       'as a fraction of its semi-major'),
    _p('geometry', 'support_noise_px', 0.0, 20.0,
       "a fit's centre and semi-major std grows to this times its missing support, "
       '1 - support (px; ellipse_noise_px at least)'),
    _p('geometry', 'pitch_sigma', 0.0, 0.05, 'std of the camera pitch to the road (rad)'),
    _p('geometry', 'model_sigma', 0.0, 1.0, 'extra ground-point std for model error (m)'),
    _p('geometry', 'size_error_frames', 1.0, 100.0,
       "frames the diameter prior's error is correlated over (variance factor)"),
    _p('geometry', 'max_range', 5.0, 200.0, 'wheels farther than this are rejected (m)'),
    _p('geometry', 'min_semi_major_px', 1.0, 50.0, 'smallest usable semi-major axis (px)'),
    _p('geometry', 'tyre_width', 0.0, 0.15,
       "tyre (tread) width, mean: the outline's share of an edge-on wheel's axis ratio (m)"),
    _p('geometry', 'tyre_width_sigma', 0.0, 0.05, 'std of the tyre width prior (m)'),
    _p('pairing', 'wheelbase_min', 0.5, 2.0, 'plausible wheelbase on the ground, lower end (m)'),
    _p('pairing', 'wheelbase_max', 0.5, 2.0, 'plausible wheelbase on the ground, upper end (m)'),
    _p('pairing', 'wheelbase_gate_sigma', 1.0, 10.0, 'pairing gate beyond the range (std)'),
    _p('pairing', 'max_log_size_ratio', 0.05, 2.0, 'largest |log| ratio of paired wheel sizes'),
    _p('pairing', 'single_wheel_extra_var', 0.0, 1.0, 'variance added for a lone wheel (m^2)'),
    _p('pairing', 'flip_sigma_fraction', 0.05, 2.0,
       'pair vectors noisier than this fraction of their length count modulo pi'),
    _p('life', 'confirm_hits', 1, 20, 'M: hits in the last N frames that confirm a track'),
    _p('life', 'confirm_window', 1, 30, 'N of the M-of-N confirmation'),
    _p('life', 'delete_misses_tentative', 1, 30, 'misses in a row that end a tentative track'),
    _p('life', 'delete_misses_confirmed', 1, 100, 'misses in a row that end a confirmed track'),
    _p('life', 'max_coast_s', 0.1, 10.0, 'longest time without an update before deletion (s)'),
    _p('filter', 'filter', None, None, f'tracking filter: one of {", ".join(FILTERS)}'),
    _p('filter', 'accel_sigma', 0.01, 10.0,
       'white acceleration noise of the UKF, and of a one-model Kalman or particle filter '
       '(m/s^2/sqrt(s))'),
    _p('filter', 'turn_accel_sigma', 0.001, 5.0, 'white turn-rate noise (rad/s^2/sqrt(s))'),
    _p('filter', 'particle_outlier_prob', 0.0, 0.5,
       'particle filter: chance that a position from fitted ellipses is an outlier (the '
       "likelihood's floor, at 3 std; ground truth none)"),
    _p('filter', 'particle_turn_accel_sigma', 0.001, 5.0,
       'particle filter white turn-rate noise (rad/s^2/sqrt(s))'),
    _p('filter', 'steady_accel_sigma', 0.01, 10.0,
       "Kalman IMM and particle modes: the steady rider's white acceleration noise "
       "(m/s^2/sqrt(s))"),
    _p('filter', 'manoeuvre_accel_sigma', 0.0, 10.0,
       "Kalman IMM and particle modes: the manoeuvring rider's white acceleration noise, "
       "0 = one model with accel_sigma (m/s^2/sqrt(s))"),
    _p('filter', 'manoeuvre_switch_prob', 0.001, 0.5,
       'Kalman IMM and particle modes: model switch probability per frame'),
    _p('filter', 'init_speed_sigma', 0.1, 20.0, "prior std of a new track's speed (m/s)"),
    _p('filter', 'init_across_speed_sigma', 0.01, 20.0,
       "least prior speed std across a new track's measured heading (m/s)"),
    _p('filter', 'max_heading_sigma_for_prior', 0.0, 3.2,
       "a noisier measured heading does not shape a new track's velocity prior (rad)"),
    _p('filter', 'heading_weave_sigma', 0.0, 0.5,
       "std of the frame heading about the mean motion (a rider's weave), added to the "
       "heading measurement's (rad)"),
    _p('filter', 'max_speed', 1.0, 40.0, 'largest cyclist speed the particles allow (m/s)'),
    _p('filter', 'n_particles', 50, 20000, 'particle filter size'),
    _p('filter', 'ct_switch_updates', 2, 50, 'CV updates before the coordinated-turn UKF starts'),
    _p('filter', 'heading_update', None, None, 'use the geometric heading as a measurement'),
    _p('filter', 'axis_ratio_heading_update', None, None,
       'Kalman: the axis-ratio heading, resolved by motion, is the heading measurement when '
       "sharper than the rear->front one; particles: a pair's vector and axis ratios weigh "
       'separately'),
    _p('filter', 'min_speed_for_heading', 0.0, 5.0, 'below it the heading is geometric (m/s)'),
    _p('filter', 'half_wheelbase', 0.2, 1.0, 'lone wheel -> cyclist centre offset (m)'),
    _p('filter', 'seed', 0, 2 ** 31 - 1, 'particle filter random seed'),
    _p('tracker', 'gate_chi2', 1.0, 100.0, 'association gate, squared Mahalanobis distance'),
    _p('tracker', 'max_dt', 0.1, 60.0, 'a longer gap between frames restarts tracking (s)'),
    _p('tracker', 'default_ego_speed', 0.0, 70.0, 'ego speed without odometry (m/s)'),
    _p('collision', 'horizon_s', 0.5, 10.0, 'prediction horizon (s)'),
    _p('collision', 'path_dt', 0.02, 1.0, 'time step of the predicted paths (s)'),
    _p('collision', 'margin_m', 0.0, 3.0, 'growth of the ego footprint (m)'),
    _p('collision', 'n_samples', 10, 10000, 'motion hypotheses per cyclist'),
    _p('collision', 'maneuver_accel_sigma', 0.0, 5.0, 'per-hypothesis acceleration std (m/s^2)'),
    _p('collision', 'maneuver_accel_mean', -3.0, 1.0,
       'mean acceleration of the hypotheses (negative: a lean toward braking) (m/s^2)'),
    _p('collision', 'maneuver_turn_sigma', 0.0, 1.0, 'per-hypothesis extra turn rate std (rad/s)'),
    _p('collision', 'ttc_critical_s', 0.0, 10.0, 'CRITICAL when TTC <= this ...'),
    _p('collision', 'p_critical', 0.0, 1.0, '... and probability >= this'),
    _p('collision', 'ttc_warning_s', 0.0, 10.0, 'WARNING when TTC <= this ...'),
    _p('collision', 'p_warning', 0.0, 1.0, '... and probability >= this'),
    _p('collision', 'ttc_caution_s', 0.0, 10.0, 'CAUTION when TTC <= this ...'),
    _p('collision', 'p_caution', 0.0, 1.0, '... and probability >= this'),
    _p('collision', 'min_updates_for_warning', 1, 50,
       'updates a track needs before it may go past CAUTION'),
    _p('collision', 'max_velocity_sigma_for_warning', 0.1, 20.0,
       'a track with a larger velocity std may not go past CAUTION (m/s)'),
    _p('collision', 'raise_frames', 1, 20, 'frames in a row a higher level must hold'),
    _p('collision', 'hold_s', 0.0, 5.0, 'a shown level lasts at least this long (s)'),
    _p('collision', 'p_hysteresis', 0.0, 0.5, 'probability slack that keeps a shown level'),
    _p('collision', 'ttc_hysteresis_s', 0.0, 3.0, 'TTC slack that keeps a shown level (s)'),
    _p('collision', 'turn_decay_s', 0.1, 100.0, "time constant of a predicted turn's fading (s)"),
    _p('collision', 'use_observed_acceleration', None, None,
       "carry the track's recent speed change over the horizon"),
    _p('collision', 'accel_window', 4, 8, 'recent track speeds the acceleration is fitted to'),
    _p('collision', 'accel_significance', 0.0, 10.0,
       'an observed acceleration moves the mean beyond this many stds'),
    _p('collision', 'accel_hold_significance', 0.0, 10.0,
       'a speed change carried last frame stays carried while its slope keeps this many stds'),
    _p('collision', 'max_observed_decel', 0.0, 10.0, 'clip of the observed deceleration (m/s^2)'),
    _p('collision', 'max_observed_accel', 0.0, 10.0, 'clip of the observed acceleration (m/s^2)'),
    _p('collision', 'use_observed_turn_rate', None, None,
       "constant-velocity filter: carry the track's recent heading change over the horizon"),
    _p('collision', 'turn_significance', 0.0, 10.0,
       'an observed turn rate moves the mean beyond this many stds'),
    _p('collision', 'max_observed_turn_rate', 0.0, 3.0, 'clip of the observed turn rate (rad/s)'),
    _p('collision', 'turn_window', 4, 8, 'recent track headings the turn rate is fitted to'),
    _p('collision', 'min_observed_turn_rate', 0.0, 2.0,
       'slower observed heading changes are a weave, not a turn (rad/s)'),
    _p('collision', 'use_lean_turn_rate', None, None,
       "any filter: the yaw rate the bicycle's lean shows is the observed turn rate (a "
       "turning filter's own in its place) when it stands out from the rider's weave"),
    _p('collision', 'lean_window', 1, 10, 'recent lean yaw rates averaged'),
    _p('collision', 'lean_weave_window', 4, 30,
       "frames before them that measure the rider's own weave"),
    _p('collision', 'lean_weave_frames', 3, 30,
       'of those, at least this many before a lean turn is called (<= lean_weave_window)'),
    _p('collision', 'lean_weave_gate', 0.0, 10.0,
       'an observed turn rate must exceed this many times the weave'),
    _p('collision', 'lean_swing_gate', 0.0, 10.0,
       "a lean turn's heading change must exceed this many times the weave's largest swing"),
    _p('collision', 'lean_young_min_rate', 0.0, 2.0,
       'a track that has seen fewer weave frames calls a lean turn at this clear yaw rate, and '
       '(kalman) carries its heading slope only at this rate (rad/s; 0: never)'),
    _p('collision', 'lean_turn_checks_unbraked', None, None,
       'while the lean shows a turn, the paths are also predicted without an observed '
       'deceleration and the more alarming prediction kept'),
    _p('collision', 'lean_max_age_s', 0.0, 1.0,
       'the last lean still counts this long after an update that showed none (s)'),
    _p('collision', 'seed', 0, 2 ** 31 - 1, 'random seed of the motion hypotheses'),
    _p('ego', 'length', 1.0, 20.0, 'ego vehicle length (m)'),
    _p('ego', 'width', 0.5, 4.0, 'ego vehicle width (m)'),
    _p('ego', 'rear_overhang', 0.0, 5.0, 'rear bumper behind the rear axle (m)'),
]
PARAMETERS_BY_NAME = {p.name: p for p in PARAMETERS}
# Parameters of the node itself (topics, camera mounting, timing), declared by the node.
NODE_PARAMETER_NAMES = frozenset({
    'ellipses_topic', 'camera_info_topic', 'odometry_topic', 'states_topic', 'warnings_topic',
    'camera.x', 'camera.y', 'camera.z', 'camera.yaw', 'camera.pitch', 'camera.roll',
    'odometry_timeout_s', 'use_sim_time'})


def default_value(spec: ParamSpec):
    cls = _GROUPS[spec.group]
    return next(f.default for f in fields(cls) if f.name == spec.field)


@dataclass(frozen=True)
class PredictorParams:
    tracker: TrackerParams
    collision: CollisionParams
    ego: EgoVehicle

    def with_filter(self, name: str) -> tuple[TrackerParams, CollisionParams]:
        tracker = replace(self.tracker, filter=replace(self.tracker.filter, filter=name))
        return tracker, self.collision


def predictor_params(values: dict[str, object], source: str = 'parameters') -> PredictorParams:
    """Build the dataclasses from {dotted name: value}; unknown names and bad values raise
    ValueError naming the source and the parameter."""
    per_group: dict[str, dict] = {g: {} for g in _GROUPS}
    for name, value in values.items():
        spec = PARAMETERS_BY_NAME.get(name)
        if spec is None:
            raise ValueError(f'{source}: unknown collision_predictor parameter {name!r}')
        default = default_value(spec)
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise ValueError(f'{source}: {name} must be true or false, got {value!r}')
        elif isinstance(default, (int, float)):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f'{source}: {name} must be a number, got {value!r}')
            if isinstance(default, int) and not float(value).is_integer():
                raise ValueError(f'{source}: {name} must be an integer, got {value!r}')
            value = type(default)(value)
            if not spec.low <= value <= spec.high:
                raise ValueError(f'{source}: {name} = {value} outside [{spec.low}, {spec.high}]')
        elif not isinstance(value, str):
            raise ValueError(f'{source}: {name} must be a string, got {value!r}')
        per_group[spec.group][spec.field] = value
    try:
        built = {g: cls(**per_group[g]) for g, cls in _GROUPS.items() if g != 'tracker'}
        tracker = TrackerParams(filter=built['filter'], geometry=built['geometry'],
                                pairing=built['pairing'], life=built['life'],
                                **per_group['tracker'])
    except ValueError as exc:
        raise ValueError(f'{source}: {exc}') from None
    return PredictorParams(tracker=tracker, collision=built['collision'], ego=built['ego'])


def _flatten(prefix: str, node: dict, out: dict[str, object]) -> None:
    for key, value in node.items():
        name = f'{prefix}.{key}' if prefix else str(key)
        if isinstance(value, dict):
            _flatten(name, value, out)
        else:
            out[name] = value


def load_predictor_params(path: Path | None = None, node_name: str = 'collision_predictor'
                          ) -> PredictorParams:
    """Parameters from a ROS 2 parameter YAML (`/**:` or `collision_predictor:` section);
    path None: the packaged config when present, else the dataclass defaults."""
    import yaml

    if path is None:
        if not DEFAULT_PARAM_FILE.is_file():
            return predictor_params({})
        path = DEFAULT_PARAM_FILE
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f'{path}: parameter file not found') from None
    except yaml.YAMLError as exc:
        raise ValueError(f'{path}: not valid YAML ({exc})') from None
    if not isinstance(doc, dict):
        raise ValueError(f'{path}: expected a mapping with a /** or {node_name} section')
    section = doc.get('/**', doc.get(node_name, doc.get(f'/{node_name}')))
    if not isinstance(section, dict) or not isinstance(section.get('ros__parameters'), dict):
        raise ValueError(f'{path}: no /** or {node_name} section with ros__parameters')
    flat: dict[str, object] = {}
    _flatten('', section['ros__parameters'], flat)
    unknown = sorted(k for k in flat if k not in PARAMETERS_BY_NAME
                     and k not in NODE_PARAMETER_NAMES)
    if unknown:
        raise ValueError(f'{path}: unknown collision_predictor parameter(s) {", ".join(unknown)}')
    core = {k: v for k, v in flat.items() if k in PARAMETERS_BY_NAME}
    return predictor_params(core, str(path))
