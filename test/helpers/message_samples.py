"""One fully populated sample of every cyclist_state_msgs type (shared by both test processes)."""
import math

from cyclist_state_ros import conversions
from cyclist_state_ros.core import types


def sample_messages() -> dict:
    header = conversions.make_header(1_418_000_000_123_456_789, 'camera_optical')
    det = types.WheelDetection(10.5, 20.25, 40.0, 80.0, 0.875, types.WHEEL_REAR, 3)
    ell = types.WheelEllipse(types.Ellipse(25.0, 50.0, 30.0, 12.0, 1.25), 0.75, 0.5, 2,
                             types.WHEEL_FRONT, 3)
    state = types.CyclistState('cyclist-7', 12.0, -3.5, 1.5, 4.0, 1.2, 4.27,
                               covariance=[[float(i * 4 + j) for j in range(4)] for i in range(4)],
                               confidence=0.9)
    warn = types.CollisionWarning('cyclist-7', types.LEVEL_WARNING, 0.65, 1.8, 6.5,
                                  predicted_path=[[12.0, -3.5], [12.1, -3.1], [12.2, -2.7]],
                                  path_dt=0.1)
    clear = types.CollisionWarning('cyclist-8', types.LEVEL_NONE, 0.0, math.inf, 20.0)
    det_array = conversions.detections_to_msg(header, 2048, 1024, [det, det])
    ell_array = conversions.ellipses_to_msg(header, [ell])
    state_array = conversions.states_to_msg(conversions.base_header(header), [state])
    warn_array = conversions.warnings_to_msg(conversions.base_header(header), [warn, clear])
    return {
        'WheelDetection': det_array.detections[0],
        'WheelDetectionArray': det_array,
        'WheelEllipse': ell_array.ellipses[0],
        'WheelEllipseArray': ell_array,
        'CyclistState': state_array.states[0],
        'CyclistStateArray': state_array,
        'CollisionWarning': warn_array.warnings[0],
        'CollisionWarningArray': warn_array,
    }
