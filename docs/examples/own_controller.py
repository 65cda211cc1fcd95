"""A controller of one's own: swing-up by partial feedback linearisation, LQR balance."""
import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from scipy.linalg import solve_continuous_are
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from pendubot_model.model import dynamics_terms, linearise, upright_equilibrium
from pendubot_msgs_py.qos import LOOP_QOS

TARGET = upright_equilibrium(np.radians(75.0))  # link 1 at 75 deg, link 2 upright
A, B = linearise(TARGET.x, TARGET.voltage)
K = B @ solve_continuous_are(A, B[:, None], np.diag([10.0, 1.0, 10.0, 1.0]), np.eye(1))


class SwingUpBalance:
    """update(t [s], x (4,) [q1, q1dot, q2, q2dot] [rad, rad/s]) -> motor voltage [V]."""

    phase = 'swing_up'

    def update(self, t: float, x: np.ndarray) -> float:
        e = x - TARGET.x
        tilt = abs(e[0] + e[2])  # link 2 from upright [rad]
        if self.phase == 'swing_up' and abs(e[0]) < 0.3 and tilt < 0.3:
            self.phase = 'balance'
        elif self.phase == 'balance' and tilt > 0.8:
            self.phase = 'fallen'  # no recovery here: 0 V from then on
        if self.phase != 'swing_up':
            return float(TARGET.voltage - K @ e) if self.phase == 'balance' else 0.0
        d11, d12, d22, h1, h2, g1, g12 = dynamics_terms(*x)
        v = 60.0 * (TARGET.q1 - x[0]) - 9.0 * x[1]  # link 1 follows this acceleration
        return (d11 - d12 * d12 / d22) * v + h1 - d12 / d22 * h2 + g1 + g12 - d12 / d22 * g12


class OwnController(Node):
    """Answers each joint_states estimate with one motor_voltage command."""

    def __init__(self) -> None:
        super().__init__('own_controller')
        self.declare_parameter('disturbance_voltage', 0.0)  # [V] added in balance
        self.law = SwingUpBalance()
        self.publisher = self.create_publisher(Float64, 'motor_voltage', LOOP_QOS)
        self.create_subscription(JointState, 'joint_states', self.on_estimate, LOOP_QOS)

    def on_estimate(self, msg: JointState) -> None:
        t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        x = np.array([msg.position[0], msg.velocity[0], msg.position[1], msg.velocity[1]])
        voltage = self.law.update(t, x)
        if self.law.phase == 'balance':
            voltage += self.get_parameter('disturbance_voltage').value
        self.publisher.publish(Float64(data=voltage))


def main() -> None:
    # SIGINT raises KeyboardInterrupt here: rclpy does not shut down under the spin
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = OwnController()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
