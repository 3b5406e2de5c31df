"""A simulated FR3 with a simulated person, behind the real libfranka protocol.

    python -m hfvc.franka_sim SCENARIO.yaml --truth truth.csv [--host 127.0.0.1] [--lockstep] [--set k=v ...]

Starts franky-sim (a libfranka-protocol FR3 simulator with MuJoCo physics at 1 kHz wall-clock,
PyPI `franky-sim`, not ours) in this process, and applies hfvc's human-partner model (the same
C++ `HumanPartner` that `hfvc run` uses) to the scenario's touch point (human.link, human.point)
at every physics step, as a MuJoCo applied force on that link's body. The hand's timeline starts
when a client starts torque control. The ground truth (the hand's force, the contact point and
its velocity, the true joint positions) is written, at 1 kHz, to the --truth file only: a
controller connected over libfranka never sees it.

It prints `hfvc-franka-sim: listening on ADDRESS` once the server accepts connections, and exits
after the scenario's duration + franka.settle_time + 10 s of torque control (600 s with
--no-person), when the client ends
torque control, or on SIGTERM / SIGINT. The server must run in its own process: in the client's
process the client's blocking connect holds the GIL and starves the server thread.

--lockstep: during torque control, from the client's first torque command on (libfranka reads
states without answering while the motion starts), the simulator waits (up to LOCKSTEP_TIMEOUT of
wall-clock time) for the client's command to each state before it takes the next physics step. Every step then
applies the command computed from the state before it: an ideal link with one cycle of delay,
whatever the load of the machine. Without it (the default, as a real robot), franky-sim steps
at 1 kHz wall-clock and keeps the last command it received, so a client slowed by the machine
acts on the robot late. The tests use it: on a loaded 2-core machine the wall-clock link ran at
a median of 1.5-1.8 ms per cycle (CI, 2026-12-18), and the stale commands, not the law, decided
the outcome.
"""
from __future__ import annotations

import argparse
import logging
import select
import signal
import sys
from pathlib import Path

import mujoco
import numpy as np

# message_id: the state sent after this step; command_id: the message id of the state that the
# torque command applied in this step answered (message_id - 1 when the command is on time)
TRUTH_COLUMNS = (["message_id", "command_id", "t", "touching", "F_x", "F_y", "F_z", "x_x", "x_y", "x_z",
                  "xd_x", "xd_y", "xd_z", "hand_x", "hand_y", "hand_z"]
                 + [f"q{i}" for i in range(1, 8)] + [f"dq{i}" for i in range(1, 8)])


LOCKSTEP_TIMEOUT = 1.0  # [s] wall-clock: a client silent for longer is left behind (it has gone)


class Truth:
    """The truth file, written as the run goes (a killed server leaves what it had)."""

    def __init__(self, path: Path):
        self.path = path
        try:
            self.f = open(path, "x", buffering=1 << 16)  # never overwrites a file
        except FileExistsError:
            raise OSError(f"--truth {path}: the file exists (choose a new name)") from None
        except OSError as e:
            raise OSError(f"--truth {path}: {e.strerror}") from None
        self.f.write(",".join(TRUTH_COLUMNS) + "\n")
        self.rows = 0

    def write(self, values):
        self.f.write(",".join(repr(float(v)) for v in values) + "\n")
        self.rows += 1
        if self.rows % 200 == 0:
            self.f.flush()

    def close(self):
        self.f.close()


class SimulatedPerson:
    """Applies the HumanPartner's force to a link point before every physics step."""

    def __init__(self, scenario, sim, robot, truth: Truth):
        import hfvc
        if scenario.human2_link != 0:
            raise ValueError(f"human2.link: must be 0 in franky-sim, which applies one hand (the second hand is "
                             f"a fault of `hfvc run`) (got {scenario.human2_link})")
        self.human = hfvc.HumanPartner(scenario)
        self.sim, self.robot, self.truth = sim, robot, truth
        self.model, self.data = sim.model, sim.data
        self.link = scenario.touch_link
        self.p_link = np.asarray(scenario.touch_point, dtype=float)
        self.body = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, f"robot0_fr3_link{self.link}")
        if self.body < 0:
            raise ValueError(f"human.link: franky-sim's scene has no body robot0_fr3_link{self.link}")
        self.dofs = [int(a) for a in robot._dof_addrs]
        self.qpos = [int(a) for a in robot._qpos_addrs]
        self.jacp = np.zeros((3, self.model.nv))
        self.steps = None  # None until torque control starts
        self.person = True
        self.server = None

    def point(self):
        """The touch point's world position and velocity at the current state."""
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)
        x = self.data.xpos[self.body] + self.data.xmat[self.body].reshape(3, 3) @ self.p_link
        mujoco.mj_jac(self.model, self.data, self.jacp, None, x, self.body)
        return x, self.jacp @ self.data.qvel

    def torque_control_active(self) -> bool:
        from franky_sim.franka_robot_server import ControlMode
        rs = self.server
        return rs is not None and rs._FrankaRobotServer__control_mode == ControlMode.TORQUE

    def pre_step(self, _sim):
        self.data.xfrc_applied[self.body, :] = 0.0
        if self.steps is None:
            if not self.torque_control_active():
                return
            x, _ = self.point()
            self.human.reset(x)
            self.steps = 0
        t = self.steps * 1e-3
        x, xd = self.point()
        F = self.human.force(t, x, xd) if self.person else np.zeros(3)
        # A force F at x: at the body's centre of mass (xipos), F and the moment (x - xipos) x F.
        self.data.xfrc_applied[self.body, :3] = F
        self.data.xfrc_applied[self.body, 3:] = np.cross(x - self.data.xipos[self.body], F)
        self.F = F
        self.steps += 1

    def post_step(self, _sim):
        """The truth of the state this step reached: the state sent next, with this message id."""
        if self.steps is None:
            return
        x, xd = self.point()
        message_id = self.server._FrankaServer__message_id
        q = [self.data.qpos[a] for a in self.qpos]
        dq = [self.data.qvel[a] for a in self.dofs]
        F = self.F
        command_id = self.server._FrankaRobotServer__current_control_command.message_id
        self.truth.write([message_id, command_id, self.steps * 1e-3, float(np.linalg.norm(F) > 0), *F, *x, *xd,
                          *self.human.hand, *q, *dq])


def wait_for_command(rs) -> bool:
    """Blocks until the client's UDP command to the last state, or a TCP message (a stop, a
    disconnection), is readable (True), or for at most LOCKSTEP_TIMEOUT (False). The server's next
    run_once() reads it."""
    socks = [x for x in (rs._FrankaServer__udp_socket, rs._tcp_socket) if x is not None]
    if not socks:
        return False
    readable, _, _ = select.select(socks, [], [], LOCKSTEP_TIMEOUT)
    return bool(readable)


def main(argv=None) -> int:
    import hfvc
    import franky_sim
    from franky_sim.mujoco_simulator import MujocoSimulator

    ap = argparse.ArgumentParser(prog="python -m hfvc.franka_sim", description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario")
    ap.add_argument("--truth", required=True, help="ground-truth CSV to write (must not exist)")
    ap.add_argument("--host", default=None, help="loopback address to bind (default: the first free 127.x.y.z)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--no-person", action="store_true", help="nobody touches the arm (friction identification)")
    ap.add_argument("--lockstep", action="store_true",
                    help="during torque control, wait for the command to each state before the next step")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)

    from .franka import BridgeError, check_fr3, parse_sets
    try:
        scenario = hfvc.load(args.scenario, parse_sets(args.set))
        check_fr3(scenario)
        truth = Truth(Path(args.truth))
    except (ValueError, BridgeError, OSError) as e:
        print(f"hfvc-franka-sim: {e}", file=sys.stderr)
        return 2
    stop = {"now": False}

    def on_signal(signum, _frame):
        stop["now"] = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    limit = 600.0 if args.no_person else scenario.duration + scenario.franka["settle_time"] + 10.0

    server_kwargs = {"hostname_candidates": [args.host]} if args.host else {}
    with MujocoSimulator() as sim:
        robot = sim.add_robot(initial_q=list(scenario.q0))
        with franky_sim.SimulationServer(sim, **server_kwargs) as server:
            person = SimulatedPerson(scenario, sim, robot, truth)
            person.server = server.robot_servers[0]
            person.person = not args.no_person
            sim.register_pre_step_callback(person.pre_step)
            sim.register_post_step_callback(person.post_step)
            print(f"hfvc-franka-sim: listening on {robot.hostname}", flush=True)
            try:
                answering = False  # lockstep: the client has sent a torque command since control began
                timeouts = 0
                while not stop["now"]:
                    if args.lockstep and answering and not wait_for_command(person.server):
                        timeouts += 1
                        if timeouts == 1:
                            print(f"hfvc-franka-sim: lockstep: no command within {LOCKSTEP_TIMEOUT} s; "
                                  f"stepping on (this step applies an older command)", flush=True)
                    server.run_once()
                    answering = person.torque_control_active() and (
                        answering or person.server._FrankaRobotServer__has_new_command)
                    if person.steps is not None:
                        if person.steps * 1e-3 > limit:
                            print("hfvc-franka-sim: time limit reached", flush=True)
                            break
                        if not person.torque_control_active():
                            print("hfvc-franka-sim: torque control ended", flush=True)
                            break
            finally:
                truth.close()
                if args.lockstep:
                    print(f"hfvc-franka-sim: lockstep: {timeouts} waits timed out", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
