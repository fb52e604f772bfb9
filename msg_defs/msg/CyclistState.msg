# Estimated state of one tracked cyclist in base_link (x forward, y left, z up; REP-103 units).
string id                          # stable over time while the track lives
geometry_msgs/Point position       # m, ground contact between the wheels
geometry_msgs/Vector3 velocity     # m/s, over ground (ego motion removed)
float64 heading                    # rad, direction of travel from base_link +x toward +y
float64 speed                      # m/s, norm of velocity
float64[16] covariance             # row-major 4x4 over (x, y, vx, vy), m and m/s
float64 confidence                 # [0, 1], track quality
