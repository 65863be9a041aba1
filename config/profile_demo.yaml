# Demo: the node drives itself from a built-in rate profile (no angular_rate publisher needed),
# publishes at 200 Hz and records a bag in the working directory.
#   mrig_gyro_node --ros-args --params-file config/default.yaml \
#       --params-file config/profile_demo.yaml
# (later files win; everything not set here keeps its default)
mrig_gyro:
  ros__parameters:
    publish_rate: 200.0
    rate_input:
      source: 'profile'
      # 0.5 rad/s for 2 s, then -0.25 rad/s for 2 s, then at rest
      profile: 'steps:0.5@0,-0.25@2,0.0@4'
    recording:
      enabled: true
      path: ''
