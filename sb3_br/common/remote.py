"""Where each agent's learner trains: in the team's process, in a worker process of its own, or as a Ray actor.

The team talks to its learners only through a :class:`LearnerHandle` per agent: store a
transition row, run a round of gradient steps, bring the learner's state back (for ``save``), get
or set its replay buffer, close. Three kinds (``learners=`` of the team):

- ``"local"`` (:class:`LocalHandle`): the learner in the team's process trains itself, one agent
  after another: the loop as it always was, with the same numbers.
- ``"process"`` (:class:`ProcessHandle`): the learner, its buffer and its training live in a
  ``spawn`` worker process (:func:`serve`), reached over a pipe; the worker ends with its parent
  (:func:`~sb3_br.zoo.workers.watch_parent`).
- ``"ray"`` (:class:`RayHandle`): the same worker code (:class:`LearnerServer`) as a Ray actor
  (``num_cpus=1``), so the learners can sit on other machines of a Ray cluster.

With a worker, the team's process keeps a full learner per agent as its *acting copy*: its policy
acts (exploration, ``predict``, evaluation, export), its schedule and noise are read there, and it
never trains. A worker receives exactly what its agent's buffer stores (own observations, joint
action, joint reward, dones, timeouts), gathered in the team process and sent in one message
with the round that needs them, and sends its actor's parameters back after every round. The
rounds of all due agents are sent first and awaited after, so they run in parallel.

Same seed, same numbers as ``"local"``: an agent's acting and training draw from one random stream
(:class:`~sb3_br.common.rng.AgentRNG`) in turn, never at once (the team waits for a round's actor
before it acts again), so the stream travels with each round -- to the worker with the request,
back with the result -- and every draw happens in the order it happens in-process.
"""

from __future__ import annotations

import contextlib
import io
import logging
import multiprocessing
import os
import pickle
import signal
import threading
import traceback
import weakref
from abc import ABC, abstractmethod
from collections.abc import Iterator, Mapping
from typing import Any, ClassVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.save_util import load_from_zip_file, recursive_setattr

from sb3_br.common.agent_view import AgentSpaceEnv, store_row
from sb3_br.common.layout import AgentLayout

LEARNER_MODES = ("local", "process", "ray")
# Seconds between two looks at a worker that has not answered yet (is it still alive?).
POLL_S = 0.1
# Seconds a closing worker gets to answer and exit before it is terminated.
CLOSE_S = 5.0
# Seconds a Ray actor may wait for a free CPU of its cluster before the team gives up.
RAY_START_S = 120.0
# Attributes of a learner that the team's process owns (it acts and counts): a worker's copies are
# stale between rounds and never overwrite the acting copy's.
TEAM_OWNED = ("num_timesteps", "_total_timesteps", "action_noise", "team_rng")
Row = tuple[Any, ...]
Spaces = tuple[spaces.Space, spaces.Space, int]


def check_learners(learners: Any, team: str, centralized: bool, ray_address: Any = None) -> None:
    """Refuse an unknown ``learners`` value, workers for a centralized team, or a stray ``ray_address``
    (one-line ``ValueError`` naming what is at fault).

    :param learners: the team's ``learners`` argument
    :param team: the team's class name, for the message
    :param centralized: whether the team reads every agent's buffer in one place (MADDPG, MASAC)
    :param ray_address: the team's ``ray_address`` argument
    """
    if not isinstance(learners, str) or learners not in LEARNER_MODES:
        allowed = ", ".join(repr(mode) for mode in LEARNER_MODES)
        raise ValueError(f"learners must be one of {allowed}, got {learners!r}.")
    if learners != "local" and centralized:
        raise ValueError(
            f"{team} cannot use learners={learners!r}: its centralized critics need every agent's data in one "
            "place (all buffers at the same rows, every agent's actor); use learners='local'."
        )
    if ray_address is not None and learners != "ray":
        raise ValueError(f"ray_address is only used with learners='ray', got learners={learners!r}.")
    if ray_address is not None and not isinstance(ray_address, str):
        raise ValueError(f"ray_address must be 'HOST:PORT' (a string), got {ray_address!r}.")


# ---------------------------------------------------------------------------------------- the worker side
class RecordingLogger(Logger):
    """A worker learner's logger: keeps what ``train()`` records, for the team to file under the agent."""

    def __init__(self) -> None:
        super().__init__(None, [])
        self.calls: list[tuple[str, str, Any, Any]] = []

    def record(self, key: str, value: Any, exclude: str | tuple[str, ...] | None = None) -> None:
        """Keep ``record(key, value, exclude)`` for the team's logger."""
        self.calls.append(("record", key, value, exclude))

    def record_mean(self, key: str, value: Any, exclude: str | tuple[str, ...] | None = None) -> None:
        """Keep ``record_mean(key, value, exclude)`` for the team's logger."""
        self.calls.append(("record_mean", key, value, exclude))

    def dump(self, step: int = 0) -> None:
        """Nothing: the team's logger dumps."""

    def take(self) -> list[tuple[str, str, Any, Any]]:
        """The calls since the last ``take``."""
        calls, self.calls = self.calls, []
        return calls


def _sde_matrices(actor: Any) -> dict[str, Any] | None:
    """gSDE's exploration matrices (not parameters; SAC's ``train()`` draws new ones), or ``None`` without gSDE."""
    if not getattr(actor, "use_sde", False):
        return None
    dist = actor.action_dist
    return {k: getattr(dist, k) for k in ("exploration_mat", "exploration_matrices") if hasattr(dist, k)}


class LearnerServer:
    """One agent's learner where it trains (a worker process or a Ray actor): its buffer, its rounds.

    Built empty, then :meth:`start` loads the learner from the team's SB3 zip of it.
    """

    learner: OffPolicyAlgorithm
    layout: AgentLayout

    def start(self, agent: str, learner_class: type[OffPolicyAlgorithm], saved: bytes, env_spaces: Spaces | None,
              layout: AgentLayout, device: str, threads: int) -> int:
        """Load the learner (an empty buffer) and return this process's id.

        :param saved: the learner's SB3 zip, as ``learner.save`` writes it
        :param env_spaces: (observation space, action space, number of worlds), ``None`` without an env
        :param threads: torch threads of this worker
        """
        th.set_num_threads(threads)
        env = None if env_spaces is None else AgentSpaceEnv(*env_spaces, agent)
        self.learner = learner_class.load(io.BytesIO(saved), env=env, device=device)
        self.layout = layout
        self.recorder = RecordingLogger()
        self.learner.set_logger(self.recorder)
        return os.getpid()

    def _store(self, rows: Row | None) -> None:
        """Add the rows of :func:`pack_rows` one by one, as the team's process would have."""
        if rows is not None:
            for k in range(len(rows[0])):
                store_row(self.learner, self.layout, tuple(field[k] for field in rows))

    def train(self, rows: Row | None, acting: dict[str, Any], steps: int, num_timesteps: int,
              total_timesteps: int) -> dict[str, Any]:
        """Store ``rows``, run ``steps`` gradient steps in the agent's stream, return what the acting copy needs.

        :param acting: the acting copy's :data:`TEAM_OWNED` counters and its random stream
        :return: the actor's parameters (and gSDE matrices), the stream, ``_n_updates``, the logged values
        """
        self._store(rows)
        learner = self.learner
        learner.__dict__.update(acting)
        learner._update_current_progress_remaining(num_timesteps, total_timesteps)
        with learner.team_rng:  # type: ignore[attr-defined]
            learner.train(gradient_steps=steps, batch_size=learner.batch_size)
        actor = learner.policy.actor  # type: ignore[union-attr]
        return {"actor": actor.state_dict(), "sde": _sde_matrices(actor), "team_rng": learner.team_rng,  # type: ignore[attr-defined]
                "n_updates": learner._n_updates, "records": self.recorder.take()}

    def state(self, rows: Row | None) -> bytes:
        """Store ``rows`` and return the learner's SB3 zip (everything but its buffer)."""
        self._store(rows)
        buffer = io.BytesIO()
        self.learner.save(buffer)
        return buffer.getvalue()

    def replay_buffer(self, rows: Row | None) -> ReplayBuffer | None:
        """Store ``rows`` and return the learner's replay buffer."""
        self._store(rows)
        return self.learner.replay_buffer

    def set_replay_buffer(self, buffer: ReplayBuffer) -> None:
        """Use ``buffer`` as the learner's replay buffer (on the learner's device)."""
        for key, value in vars(buffer).items():
            if isinstance(value, np.ndarray) and not value.flags.writeable:  # Ray hands arrays over read-only
                setattr(buffer, key, value.copy())
        buffer.device = self.learner.device
        self.learner.replay_buffer = buffer


def serve(conn: Any, parent_pid: int, use_prctl: bool) -> None:
    """A worker process's loop: answer the team's requests to its :class:`LearnerServer` until told to close.

    Each request is ``(method, args)``, each answer ``("ok", value)`` or ``("error", (line, traceback))``,
    pickled by value (no shared memory). The worker ends with its parent and ignores Ctrl-C, which the
    parent handles (and then closes the worker). The process exits when the loop ends.
    """
    # Imported here: the zoo's package is only needed once a worker runs.
    from sb3_br.zoo.workers import watch_parent

    watch_parent(parent_pid, use_prctl=use_prctl)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    server = LearnerServer()
    while True:
        try:
            method, args = pickle.loads(conn.recv_bytes())
        except (EOFError, OSError):  # the team's end is gone
            break
        if method == "close":
            conn.send_bytes(pickle.dumps(("ok", None)))
            break
        try:
            reply = pickle.dumps(("ok", getattr(server, method)(*args)), protocol=pickle.HIGHEST_PROTOCOL)
        except Exception as exc:  # any failure of the learner goes back to the team, which raises it
            reply = pickle.dumps(("error", (f"{type(exc).__name__}: {exc}", traceback.format_exc())))
        conn.send_bytes(reply)
    conn.close()
    # Nothing is left to flush, and the usual way out (interpreter and torch teardown) takes half a second.
    os._exit(0)


# ---------------------------------------------------------------------------------------- the team side
def pack_rows(rows: list[Row]) -> Row | None:
    """Rows waiting for a worker as one array per field, (k, B, ...): a thousand rows of small arrays
    pickle a hundred times slower one by one. ``None`` when no row waits."""
    if not rows:
        return None
    return tuple(np.stack(field) for field in zip(*rows))


def apply_state(learner: OffPolicyAlgorithm, saved: bytes) -> None:
    """Make ``learner`` (an acting copy) the learner saved in ``saved``, in place, but for what the team owns.

    As SB3's ``load`` puts a zip back (attributes, state dicts, other tensors), without building a new
    learner or reseeding anything; the acting copy's :data:`TEAM_OWNED` attributes stay as they are.
    """
    data, params, variables = load_from_zip_file(io.BytesIO(saved), device=learner.device)
    learner.__dict__.update({k: v for k, v in data.items() if k not in TEAM_OWNED})
    learner.set_parameters(params, exact_match=True, device=learner.device)
    for name, value in (variables or {}).items():
        if value is not None:
            recursive_setattr(learner, f"{name}.data", value.data)


class LearnerHandle(ABC):
    """The team's side of one agent's learner, wherever the learner trains.

    :param agent: the agent's name
    :param learner: the agent's learner in the team's process (the one that trains with ``"local"``,
        the acting copy otherwise)
    :param layout: the agent's place in the team (what an independent learner stores)
    """

    kind: ClassVar[str]

    def __init__(self, agent: str, learner: OffPolicyAlgorithm, layout: AgentLayout) -> None:
        self.agent = agent
        self.learner = learner
        self.layout = layout

    @abstractmethod
    def store(self, row: Row) -> None:
        """Store one buffer row ``(obs, next_obs, joint_action, joint_reward, terminated, truncated)``."""

    @abstractmethod
    def start_round(self, steps: int, num_timesteps: int, total_timesteps: int) -> None:
        """Start a round of ``steps`` gradient steps (``total_timesteps`` >= 1 sets the progress)."""

    @abstractmethod
    def finish_round(self) -> None:
        """Wait for the round and bring its actor (and logged values) to the acting copy."""

    @abstractmethod
    def start_sync(self) -> None:
        """Start bringing the learner's whole state (all networks, optimizers, counters) to the acting copy."""

    @abstractmethod
    def finish_sync(self) -> None:
        """Finish :meth:`start_sync`."""

    @abstractmethod
    def replay_buffer(self) -> ReplayBuffer | None:
        """The learner's replay buffer (everything stored so far)."""

    @abstractmethod
    def set_replay_buffer(self, buffer: ReplayBuffer) -> None:
        """Replace the learner's replay buffer."""

    @abstractmethod
    def close(self) -> None:
        """End the learner's worker, if any (idempotent)."""

    @property
    def alive(self) -> bool:
        """Whether the learner answers (always, in the team's process)."""
        return True


class LocalHandle(LearnerHandle):
    """The learner trains in the team's process, exactly as the team always ran it."""

    kind = "local"

    def store(self, row: Row) -> None:
        """Store the row in the learner's buffer at once."""
        store_row(self.learner, self.layout, row)

    def start_round(self, steps: int, num_timesteps: int, total_timesteps: int) -> None:
        """Run the round now, in the agent's own random stream."""
        learner = self.learner
        learner._update_current_progress_remaining(num_timesteps, total_timesteps)
        with learner.team_rng:  # type: ignore[attr-defined]
            learner.train(gradient_steps=steps, batch_size=learner.batch_size)
        learner.policy.set_training_mode(False)  # type: ignore[union-attr]  # acting calls the policy directly

    def finish_round(self) -> None:
        """Nothing to wait for."""

    def start_sync(self) -> None:
        """Nothing to bring: the learner is here."""

    def finish_sync(self) -> None:
        """Nothing to bring: the learner is here."""

    def close(self) -> None:
        """Nothing to end."""

    def replay_buffer(self) -> ReplayBuffer | None:
        """The learner's own buffer."""
        return self.learner.replay_buffer

    def set_replay_buffer(self, buffer: ReplayBuffer) -> None:
        """Use ``buffer`` (on the learner's device)."""
        buffer.device = self.learner.device
        self.learner.replay_buffer = buffer


class RemoteHandle(LearnerHandle):
    """A learner in a worker: rows wait here for the next request, one request at a time is outstanding.

    Subclasses move requests (:meth:`_submit`, :meth:`_result`); a worker that fails or dies is a
    one-line ``RuntimeError`` naming the agent.
    """

    where: ClassVar[str]

    def __init__(self, agent: str, learner: OffPolicyAlgorithm, layout: AgentLayout) -> None:
        super().__init__(agent, learner, layout)
        self._rows: list[Row] = []
        self._outstanding: str | None = None
        self._closed = False
        self._lost: str | None = None  # how the worker died, once it did

    @property
    def alive(self) -> bool:
        """Whether the worker is still there to answer (not closed, not dead)."""
        return not self._closed and self._lost is None

    @abstractmethod
    def _send(self, method: str, args: tuple[Any, ...]) -> None: ...

    @abstractmethod
    def _receive(self, method: str) -> Any: ...

    def _submit(self, method: str, *args: Any) -> None:
        if self._lost is not None:
            raise RuntimeError(f"The learner of agent {self.agent!r} ({self.where}) {self._lost}: its learner and "
                               "buffer are lost; load the last saved team to go on.")
        if self._closed:
            raise RuntimeError(f"The learner of agent {self.agent!r} was closed (close()): its worker and replay "
                               "buffer are gone; load the saved team again to go on training.")
        if self._outstanding is not None:
            raise RuntimeError(f"The learner of agent {self.agent!r} still owes an answer to {self._outstanding!r}.")
        self._send(method, args)
        self._outstanding = method

    def _result(self) -> Any:
        method, self._outstanding = self._outstanding, None
        assert method is not None, "no request is outstanding"
        return self._receive(method)

    def _call(self, method: str, *args: Any) -> Any:
        self._submit(method, *args)
        return self._result()

    def _take_rows(self) -> Row | None:
        rows, self._rows = self._rows, []
        return pack_rows(rows)

    def store(self, row: Row) -> None:
        """Keep the row until the next request carries it to the worker."""
        self._rows.append(row)

    def start_round(self, steps: int, num_timesteps: int, total_timesteps: int) -> None:
        """Send the waiting rows, the agent's stream and counters, and the round's size."""
        acting = {key: getattr(self.learner, key) for key in ("num_timesteps", "_total_timesteps", "team_rng")}
        self._submit("train", self._take_rows(), acting, steps, num_timesteps, total_timesteps)

    def finish_round(self) -> None:
        """Load the round's actor into the acting copy, take its stream back, file its logged values."""
        result = self._result()
        learner = self.learner
        actor = learner.policy.actor  # type: ignore[union-attr]
        actor.load_state_dict(result["actor"])
        for key, value in (result["sde"] or {}).items():
            setattr(actor.action_dist, key, value)
        learner.team_rng = result["team_rng"]  # type: ignore[attr-defined]
        learner._n_updates = result["n_updates"]
        for method, key, value, exclude in result["records"]:
            getattr(learner.logger, method)(key, value, exclude)

    def start_sync(self) -> None:
        """Ask for the learner's SB3 zip (the waiting rows go with the request)."""
        if not self._closed:
            self._submit("state", self._take_rows())

    def finish_sync(self) -> None:
        """Put the worker's learner into the acting copy (:func:`apply_state`)."""
        if not self._closed:
            apply_state(self.learner, self._result())

    def replay_buffer(self) -> ReplayBuffer | None:
        """The worker's buffer, with every row stored so far."""
        return self._call("replay_buffer", self._take_rows())

    def set_replay_buffer(self, buffer: ReplayBuffer) -> None:
        """Replace the worker's buffer (rows not sent yet are dropped, as a local buffer's would be)."""
        self._rows = []
        self._call("set_replay_buffer", buffer)

    def _failed(self, method: str, line: str, remote_traceback: str | None = None) -> RuntimeError:
        error = RuntimeError(f"The learner of agent {self.agent!r} ({self.where}) failed in {method}(): {line}")
        if remote_traceback:
            error.add_note(remote_traceback)
        return error


def _end_process(process: Any, conn: Any) -> None:
    """Close the pipe and end the worker: its loop returns once the pipe is gone; terminate it if not."""
    conn.close()
    process.join(CLOSE_S)
    if process.is_alive():
        process.terminate()
        process.join(CLOSE_S)
    if process.is_alive():
        process.kill()
        process.join(CLOSE_S)


class ProcessHandle(RemoteHandle):
    """The learner in a ``spawn`` worker process of this machine (:func:`serve`), reached over a pipe.

    Waiting for an answer looks every :data:`POLL_S` seconds whether the worker still lives, so a
    worker that dies is an error naming the agent, never a hang. The worker ends with the team's
    process; :meth:`close` ends it, and a finalizer does when the handle is collected or the
    interpreter exits.
    """

    kind = "process"

    def __init__(self, agent: str, learner: OffPolicyAlgorithm, layout: AgentLayout) -> None:
        super().__init__(agent, learner, layout)
        context = multiprocessing.get_context("spawn")  # a fresh interpreter: no forked torch state
        self._conn, child = context.Pipe()
        # PR_SET_PDEATHSIG fires when the creating *thread* ends: only ask for it from the main thread.
        use_prctl = threading.current_thread() is threading.main_thread()
        self._process = context.Process(target=serve, args=(child, os.getpid(), use_prctl), daemon=True,
                                        name=f"sb3-br-learner-{agent}")
        self._process.start()
        child.close()
        self.pid: int = self._process.pid  # type: ignore[assignment]
        self.where = f"worker process {self.pid}"
        self._finalizer = weakref.finalize(self, _end_process, self._process, self._conn)

    def _died(self, method: str) -> RuntimeError:
        self._process.join(POLL_S)
        code = self._process.exitcode
        how = (f"killed by signal {signal.Signals(-code).name}" if code is not None and code < 0
               else f"exit status {code}")
        self._lost = f"died ({how}) while the team waited for {method}()"
        return RuntimeError(f"The learner of agent {self.agent!r} ({self.where}) {self._lost}; the agent's learner "
                            "and buffer are lost.")

    def _send(self, method: str, args: tuple[Any, ...]) -> None:
        data = pickle.dumps((method, args), protocol=pickle.HIGHEST_PROTOCOL)
        try:
            self._conn.send_bytes(data)
        except OSError:  # a broken pipe: the worker is gone
            raise self._died(method) from None

    def _receive(self, method: str) -> Any:
        try:
            while not self._conn.poll(POLL_S):
                if not self._process.is_alive() and not self._conn.poll(0):
                    raise self._died(method)
            status, value = pickle.loads(self._conn.recv_bytes())
        except (EOFError, OSError):
            raise self._died(method) from None
        if status == "error":
            raise self._failed(method, *value)
        return value

    def close(self) -> None:
        """Ask the worker to exit, then make sure it did (idempotent)."""
        if not self._closed and self._outstanding is None and self._process.is_alive():
            try:
                self._conn.send_bytes(pickle.dumps(("close", ())))
                self._conn.poll(CLOSE_S)
            except OSError:
                pass
        self._closed = True
        self._finalizer()


_RAY_ACTOR: Any = None


def _ray_actor_class(ray: Any) -> Any:
    """:class:`LearnerServer` as a Ray actor class of one CPU, made once per process."""
    global _RAY_ACTOR
    if _RAY_ACTOR is None:
        _RAY_ACTOR = ray.remote(num_cpus=1, max_restarts=0)(LearnerServer)
    return _RAY_ACTOR


class RayHandle(RemoteHandle):
    """The learner as a Ray actor (one CPU), on whichever machine of the cluster Ray places it.

    A dead actor (its process or its machine gone) makes Ray's ``get`` raise: an error naming the agent.
    """

    kind = "ray"

    def __init__(self, agent: str, learner: OffPolicyAlgorithm, layout: AgentLayout, ray: Any) -> None:
        super().__init__(agent, learner, layout)
        self._ray = ray
        self.actor = _ray_actor_class(ray).options(name=None).remote()
        self.where = "Ray actor"
        self._ref: Any = None

    def _send(self, method: str, args: tuple[Any, ...]) -> None:
        self._ref = getattr(self.actor, method).remote(*args)

    def _receive(self, method: str) -> Any:
        ref, self._ref = self._ref, None
        exceptions = self._ray.exceptions
        if method == "start":
            ready, _ = self._ray.wait([ref], timeout=RAY_START_S)
            if not ready:
                raise RuntimeError(f"The learner of agent {self.agent!r} got no CPU of the Ray cluster within "
                                   f"{RAY_START_S:g} s (each learner is a Ray actor of num_cpus=1).")
        try:
            return self._ray.get(ref)
        except exceptions.RayTaskError as exc:
            cause = exc.cause if isinstance(exc.cause, BaseException) else exc
            raise self._failed(method, f"{type(cause).__name__}: {cause}".splitlines()[0]) from None
        except exceptions.RayError as exc:
            first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
            self._lost = f"died while the team waited for {method}() ({first})"
            raise RuntimeError(f"The learner of agent {self.agent!r} ({self.where}) {self._lost}") from None

    def close(self) -> None:
        """End the actor (idempotent)."""
        if not self._closed:
            self._closed = True
            with contextlib.suppress(Exception):  # Ray already shut down or the actor gone: nothing to end
                self._ray.kill(self.actor, no_restart=True)


# ---------------------------------------------------------------------------------------- Ray's connection
def connect_ray(address: str | None, n_agents: int) -> Any:
    """The ``ray`` module, connected: to ``address``, to the Ray this process already runs, or to a new
    local one (quiet, no dashboard, at least one CPU per agent).

    An unreachable address is a one-line ``ValueError`` within seconds (the address is probed first:
    ``ray.init`` retries for minutes), and so is a cluster with fewer CPUs than the team has agents.
    """
    try:
        import ray
    except ImportError:
        raise ValueError("learners='ray' needs Ray, which is not installed: pip install 'sb3-br[ray]'") from None
    if address is not None:
        # The grid commands' probe (TCP, then one GCS call): the same check for --ray-address and ray_address.
        from sb3_br.zoo.ray_backend import probe_address
        from sb3_br.zoo.utils import ZooError

        try:
            probe_address(address)
        except ZooError as exc:
            raise ValueError(str(exc).replace("--ray-address", "ray_address", 1)) from None
    quiet = {"log_to_driver": False, "logging_level": logging.ERROR}
    if ray.is_initialized():
        current = ray.get_runtime_context().gcs_address
        if address is not None and current.rpartition(":")[2] != address.rpartition(":")[2]:
            raise ValueError(f"ray_address {address}: this process is already connected to the Ray cluster at {current}.")
    elif address is None:
        ray.init(num_cpus=max(os.cpu_count() or 1, n_agents), include_dashboard=False, **quiet)
    else:
        try:
            ray.init(address=address, **quiet)
        except Exception as exc:  # a version mismatch, a refused session, ...
            first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
            raise ValueError(f"ray_address {address}: Ray could not connect: {first}") from None
    cpus = ray.cluster_resources().get("CPU", 0)
    if cpus < n_agents:
        raise ValueError(f"learners='ray' places each of the {n_agents} learners on one CPU, but the Ray cluster "
                         f"has {cpus:g} CPUs.")
    return ray


# ---------------------------------------------------------------------------------------- the team's calls
def start_handles(
    kind: str,
    learners: Mapping[str, OffPolicyAlgorithm],
    layouts: Mapping[str, AgentLayout],
    env_spaces: Mapping[str, Spaces] | None,
    device: str,
    ray_address: str | None = None,
    threads: int = 1,
) -> dict[str, LearnerHandle]:
    """One handle per agent; with workers, every worker started (in parallel) from its acting copy.

    :param kind: one of :data:`LEARNER_MODES`
    :param learners: agent -> its learner in the team's process
    :param env_spaces: agent -> (observation space, action space, worlds), ``None`` without an env
    :param device: torch device of the workers' learners
    :param threads: torch threads of each worker
    """
    if kind == "local":
        return {name: LocalHandle(name, learner, layouts[name]) for name, learner in learners.items()}
    ray = connect_ray(ray_address, len(learners)) if kind == "ray" else None
    handles: dict[str, RemoteHandle] = {}
    try:
        for name, learner in learners.items():  # every worker boots at once, then each loads its learner
            handles[name] = (ProcessHandle(name, learner, layouts[name]) if ray is None
                             else RayHandle(name, learner, layouts[name], ray))
        for name, handle in handles.items():
            saved = io.BytesIO()
            handle.learner.save(saved)
            spaces_of = None if env_spaces is None else env_spaces[name]
            handle._submit("start", name, type(handle.learner), saved.getvalue(), spaces_of, layouts[name],
                           device, threads)
        for handle in handles.values():
            handle._result()
            handle.learner.replay_buffer = None  # the worker's buffer is the agent's buffer
    except BaseException:
        close_handles(handles)
        raise
    return dict(handles)


def _finish_all(handles: list[LearnerHandle], finish: str) -> None:
    """Call ``finish`` on every handle (each owes an answer), then raise the first error."""
    errors = []
    for handle in handles:
        try:
            getattr(handle, finish)()
        except Exception as exc:  # collect: every other worker's answer is still read
            errors.append(exc)
    if errors:
        raise errors[0]


def run_rounds(handles: Mapping[str, LearnerHandle], rounds: Mapping[str, int], num_timesteps: int,
               total_timesteps: int) -> None:
    """Run every agent's round: all started first, then all awaited (in parallel with workers).

    :param rounds: agent -> gradient steps, in the order the agents train (``"local"`` runs them in turn)
    """
    started: list[LearnerHandle] = []
    try:
        for name, steps in rounds.items():
            handles[name].start_round(steps, num_timesteps, total_timesteps)
            started.append(handles[name])
    finally:
        _finish_all(started, "finish_round")


def sync_handles(handles: Mapping[str, LearnerHandle]) -> None:
    """Bring every worker's learner (all networks, optimizers, counters) into its acting copy."""
    started: list[LearnerHandle] = []
    try:
        for handle in handles.values():
            handle.start_sync()
            started.append(handle)
    finally:
        _finish_all(started, "finish_sync")


def close_handles(handles: Mapping[str, LearnerHandle], sync: bool = False) -> None:
    """End every worker (idempotent; a dead worker is skipped).

    :param sync: first bring every live worker's learner into its acting copy (:func:`sync_handles`)
    """
    try:
        if sync:
            sync_handles({name: handle for name, handle in handles.items() if handle.alive})
    finally:
        for handle in handles.values():
            handle.close()


class ReplayBuffers(Mapping):
    """The team's ``replay_buffer``: agent -> its buffer, fetched from its learner when asked for.

    A worker's buffer crosses to the team's process only when it is read (SB3's
    ``CheckpointCallback`` merely checks that the team has buffers before it saves them).
    """

    def __init__(self, handles: Mapping[str, LearnerHandle]) -> None:
        self._handles = handles

    def __getitem__(self, agent: str) -> ReplayBuffer | None:
        return self._handles[agent].replay_buffer()

    def __iter__(self) -> Iterator[str]:
        return iter(self._handles)

    def __len__(self) -> int:
        return len(self._handles)
