"""``ros2 launch finger_tap finger_tap.launch.py frequency:=6.0``: the nodes of ``finger-tap bringup``.

The node list, parameters and start order come from ``finger_tap.commands.bringup.node_processes``,
so the launch file and the bring-up cannot drift apart. Arguments: ``frequency`` (Hz),
``coefficients`` (coefficient YAML; empty: the optimizer solves at start), ``params``
(model parameter file; empty: the installed config/finger.yaml), ``real_time_factor``
(0 = lockstep), ``rate`` and ``publish_rate`` (Hz), ``quick`` (small solve budget).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from finger_tap.commands.bringup import node_processes
from finger_tap.model.parameter_file import default_parameters_path

ARGUMENTS = {
    "frequency": ("6.0", "tapping frequency, Hz"),
    "coefficients": ("", "coefficient YAML to start from; empty: the optimizer solves at start"),
    "params": ("", "model parameter file; empty: the installed config/finger.yaml"),
    "real_time_factor": ("1.0", "simulated s per wall s; 0 = lockstep"),
    "rate": ("1000.0", "muscle_excitation samples per simulated s, Hz"),
    "publish_rate": ("1000.0", "joint_states per simulated s, Hz"),
    "quick": ("false", "small optimizer budget"),
}


def _nodes(context):
    value = {name: LaunchConfiguration(name).perform(context) for name in ARGUMENTS}
    params_file = value["params"] or str(default_parameters_path())
    processes = node_processes(
        params_file=params_file, frequency=float(value["frequency"]), coefficients=value["coefficients"] or None,
        real_time_factor=float(value["real_time_factor"]), rate=float(value["rate"]),
        publish_rate=float(value["publish_rate"]), quick=value["quick"].lower() == "true")
    return [
        Node(package="finger_tap", executable=p.executable, name=p.executable, output="screen",
             parameters=[p.params_file, dict(p.parameters)])
        for p in processes
    ]


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription([
        *(DeclareLaunchArgument(name, default_value=default, description=text)
          for name, (default, text) in ARGUMENTS.items()),
        OpaqueFunction(function=_nodes),
    ])
