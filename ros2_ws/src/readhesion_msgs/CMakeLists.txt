cmake_minimum_required(VERSION 3.8)
project(readhesion_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/WheelsetState.msg"
  "msg/MotorState.msg"
  "msg/EncoderPulses.msg"
  "msg/WheelSpeed.msg"
  "msg/TorsionEstimate.msg"
  "msg/VibrationStatus.msg"
  "msg/DriverDemand.msg"
  "msg/TorqueCommand.msg"
  "msg/StepTiming.msg"
  DEPENDENCIES std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
