"""The topic contract of docs/design.md §7.2, in one place (names, ROS types, frame ids).

Used by the bag writer/reader, the offline simulator and the nodes.
"""

SPEED_REFERENCE = "/drive/speed_reference"
LOAD_TORQUE = "/drive/load_torque"
PHASE_CURRENTS = "/motor/phase_currents"
MOTOR_JOINT_STATE = "/motor/joint_state"
MOTOR_ROTOR_FLUX = "/motor/rotor_flux"
VOLTAGE_COMMAND = "/controller/voltage_command"
PHASE_VOLTAGES = "/inverter/phase_voltages"
EST_JOINT_STATE = "/estimator/joint_state"
EST_ROTOR_FLUX = "/estimator/rotor_flux"
EST_ROTOR_RESISTANCE = "/estimator/rotor_resistance"
# Project extensions (documented in the README):
EST_STATOR_CURRENT = "/estimator/stator_current"  # x, y = i_s_hat alpha, beta; z = magnitude
EST_STATOR_FLUX = "/estimator/stator_flux"  # x, y = psi_s_hat alpha, beta; z = magnitude
EST_ROTOR_CURRENT = "/estimator/rotor_current"  # x, y = i_r_hat alpha, beta; z = magnitude
EST_HEALTH = "/estimator/health"  # diagnostic_msgs/DiagnosticArray, on change
CLOCK = "/clock"
# Commands of a live run (std_msgs/Float64, SI; not recorded, not lock-step: nodes/live.py)
CMD_SPEED = "/drive/cmd/speed"  # mechanical speed command, rad/s
CMD_LOAD_TORQUE = "/drive/cmd/load_torque"  # load torque command, N m

# The topics that feed nothing in the loop: published and recorded every telemetry.every-th
# sample (k = 0, N, 2N, ...; docs/design.md §7.2); every other lock-step topic every sample.
TELEMETRY = (
    EST_ROTOR_RESISTANCE,
    EST_STATOR_CURRENT,
    EST_STATOR_FLUX,
    EST_ROTOR_CURRENT,
    MOTOR_ROTOR_FLUX,
)

VECTOR3_STAMPED = "geometry_msgs/msg/Vector3Stamped"
JOINT_STATE = "sensor_msgs/msg/JointState"
WRENCH_STAMPED = "geometry_msgs/msg/WrenchStamped"
DIAGNOSTIC_ARRAY = "diagnostic_msgs/msg/DiagnosticArray"
CLOCK_TYPE = "rosgraph_msgs/msg/Clock"
FLOAT64 = "std_msgs/msg/Float64"
COMMANDS = {CMD_SPEED: FLOAT64, CMD_LOAD_TORQUE: FLOAT64}

TYPES = {
    SPEED_REFERENCE: JOINT_STATE,
    LOAD_TORQUE: WRENCH_STAMPED,
    PHASE_CURRENTS: VECTOR3_STAMPED,
    MOTOR_JOINT_STATE: JOINT_STATE,
    MOTOR_ROTOR_FLUX: VECTOR3_STAMPED,
    VOLTAGE_COMMAND: VECTOR3_STAMPED,
    PHASE_VOLTAGES: VECTOR3_STAMPED,
    EST_JOINT_STATE: JOINT_STATE,
    EST_ROTOR_FLUX: VECTOR3_STAMPED,
    EST_ROTOR_RESISTANCE: VECTOR3_STAMPED,
    EST_STATOR_CURRENT: VECTOR3_STAMPED,
    EST_STATOR_FLUX: VECTOR3_STAMPED,
    EST_ROTOR_CURRENT: VECTOR3_STAMPED,
    EST_HEALTH: DIAGNOSTIC_ARRAY,
    CLOCK: CLOCK_TYPE,
}

# The plant options' ground truth (docs/design.md §7.2), geometry_msgs/Vector3Stamped, frame
# "": published by the plant only when the scenario's plant option is on, so they are not
# contract topics (TYPES: every run has those); the recorder takes them with -p topics:=[...].
PLANT_STATOR_INDUCTANCE = "/motor/stator_inductance"  # x = L_s(psi_s) (H), y = |psi_s| (Wb)
PLANT_TEMPERATURE = "/motor/temperature"  # x = theta_s, y = theta_r: rises (K)
PLANT_RESISTANCE = "/motor/resistance"  # x = R_s, y = R_r (ohm) at those temperatures
# carrier PWM: the period average of the switched phase voltages (V) over the period that
# starts at the stamp (as /inverter/phase_voltages, which then carries the command the legs
# switch from): only the plant, which switches, knows it; frame "abc"
PLANT_PHASE_VOLTAGES = "/motor/phase_voltages"
TRUTH = {  # topic: (option, (the recorded signals in x, y, z; None: z = 0), frame_id)
    PLANT_STATOR_INDUCTANCE: ("saturation", ("L_s_true", "psi_s_true", None), ""),
    PLANT_TEMPERATURE: ("thermal", ("theta_s", "theta_r", None), ""),
    PLANT_RESISTANCE: ("thermal", ("R_s_true", "R_r_true", None), ""),
    PLANT_PHASE_VOLTAGES: ("pwm", ("v_a_switched", "v_b_switched", "v_c_switched"), "abc"),
}
SWITCHED = PLANT_PHASE_VOLTAGES  # its stamp is one sample behind the plant's (period start)

# frame_id written in each stamped message: phase quantities "abc", space vectors
# "alpha_beta", the rotor joint "" (JointState carries the joint name instead).
FRAME_ABC = "abc"
FRAME_AB = "alpha_beta"
