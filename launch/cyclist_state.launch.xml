<!-- The cyclist_state graph on a real ROS 2 Jazzy install: `ros2 launch cyclist_state_ros cyclist_state.launch.xml`.
     Topics are node parameters (see config/<node>.param.yaml); override them with a params file. -->
<launch>
  <arg name="params_file" default="$(find-pkg-share cyclist_state_ros)/config/empty.param.yaml"
       description="extra parameter file applied to every node"/>
  <arg name="image_topic" default="/camera/image_raw"/>
  <arg name="camera_info_topic" default="/camera/camera_info"/>
  <arg name="odometry_topic" default="/vehicle/odometry"/>
  <arg name="device" default="cpu" description="wheel detector device: cpu or cuda"/>
  <arg name="debug_image" default="false"
       description="also run debug_overlay: results drawn on /cyclist/debug_image"/>
  <!-- 6 MB images between processes on one host need Fast DDS shared memory -->
  <set_env name="FASTRTPS_DEFAULT_PROFILES_FILE"
           value="$(find-pkg-share cyclist_state_ros)/config/fastdds_shm.xml"/>

  <node pkg="cyclist_state_ros" exec="wheel_detector" name="wheel_detector" output="screen">
    <param from="$(find-pkg-share cyclist_state_ros)/config/wheel_detector.param.yaml"/>
    <param from="$(var params_file)"/>
    <param name="image_topic" value="$(var image_topic)"/>
    <param name="device" value="$(var device)"/>
  </node>

  <node pkg="cyclist_state_ros" exec="ellipse_fitter" name="ellipse_fitter" output="screen">
    <param from="$(find-pkg-share cyclist_state_ros)/config/ellipse_fitter.param.yaml"/>
    <param from="$(var params_file)"/>
    <param name="image_topic" value="$(var image_topic)"/>
  </node>

  <node pkg="cyclist_state_ros" exec="collision_predictor" name="collision_predictor" output="screen">
    <param from="$(find-pkg-share cyclist_state_ros)/config/collision_predictor.param.yaml"/>
    <param from="$(var params_file)"/>
    <param name="camera_info_topic" value="$(var camera_info_topic)"/>
    <param name="odometry_topic" value="$(var odometry_topic)"/>
  </node>

  <!-- Draws with the predictor's camera mounting: its parameter file comes first. -->
  <node pkg="cyclist_state_ros" exec="debug_overlay" name="debug_overlay" output="screen"
        if="$(var debug_image)">
    <param from="$(find-pkg-share cyclist_state_ros)/config/collision_predictor.param.yaml"/>
    <param from="$(find-pkg-share cyclist_state_ros)/config/debug_overlay.param.yaml"/>
    <param from="$(var params_file)"/>
    <param name="image_topic" value="$(var image_topic)"/>
    <param name="camera_info_topic" value="$(var camera_info_topic)"/>
  </node>
</launch>
