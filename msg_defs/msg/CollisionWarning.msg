# Predicted conflict of one cyclist with the ego vehicle's path.
uint8 LEVEL_NONE=0
uint8 LEVEL_CAUTION=1
uint8 LEVEL_WARNING=2
uint8 LEVEL_CRITICAL=3

string cyclist_id                      # CyclistState.id
uint8 level                            # LEVEL_* constant, with hysteresis
float64 probability                    # [0, 1], probability of entering the ego footprint in the horizon
float64 time_to_collision              # s, first time inside the ego footprint; +inf when none in the horizon
float64 distance                       # m, current distance from the ego footprint
geometry_msgs/Point[] predicted_path   # base_link (at the header stamp), one point every path_dt
float64 path_dt                        # s
