"""A worker process: runs one trial's learner with the web teacher, then stores its metrics.

The supervisor forks it from its fork server (``run(trial_id, token, settings, log)``);
by hand: ``python -m app.workers.run_trial TRIAL_ID WORKER_TOKEN`` with the settings in
``DUALGUIDE_*`` environment variables. Exit codes: 0 finished (or stopped because its
lease was lost), 1 crashed (the supervisor restarts it from its checkpoint).

``DUALGUIDE_WORKER_PROFILE=DIR`` in the server's environment: each forked worker writes a
cProfile of its run, timed in CPU seconds (``time.process_time``, all its threads), to
``DIR/trial-<id>-<pid>.prof`` (read with ``pstats``).
"""

from __future__ import annotations

import ctypes
import os
import signal
import socket
import sys
import threading
import time
import traceback
from typing import Any

from app.status import TrialStatus

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")


def _die_with_parent() -> None:
    """Ask Linux to SIGKILL this process when the server dies (no orphan learners)."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except OSError:
        pass


def main(argv: list[str]) -> int:
    """Run trial ``argv[0]`` under lease ``argv[1]`` with settings from the environment."""
    from app.core.config import load_settings

    return run(int(argv[0]), argv[1], load_settings())


def _release_fork_server() -> None:
    """Drop this worker's copy of the fork server's keep-alive pipe.

    multiprocessing hands every forked child the write end of that pipe, so the fork
    server would outlive a SIGKILLed server as long as one worker lives, and the worker
    (which dies with its parent, the fork server) would live on too. Without the copy, the
    fork server sees EOF when the server dies, exits, and takes its workers with it.
    """
    from multiprocessing import forkserver

    server = getattr(forkserver, "_forkserver", None)
    fd = getattr(server, "_forkserver_alive_fd", None)
    if fd is not None:
        try:
            os.close(fd)
        except OSError:
            pass
        server._forkserver_alive_fd = None


def process_entry(trial_id: int, token: str, settings: Any, log_path: str) -> None:
    """The target of a forked worker: output to the trial's log, exit with run()'s code."""
    _release_fork_server()
    fd = os.open(log_path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    os.close(fd)
    sys.stdout = os.fdopen(1, "w", buffering=1, closefd=False)
    sys.stderr = os.fdopen(2, "w", buffering=1, closefd=False)
    profile_dir = os.environ.get("DUALGUIDE_WORKER_PROFILE")
    if profile_dir:  # a developer's CPU profile of this worker (BENCHMARKS.md, browser wait)
        import cProfile

        profile = cProfile.Profile(time.process_time)
        code = profile.runcall(run, trial_id, token, settings)
        profile.dump_stats(os.path.join(profile_dir, f"trial-{trial_id}-{os.getpid()}.prof"))
    else:
        code = run(trial_id, token, settings)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def run(trial_id: int, token: str, settings: Any, remote: Any = None) -> int:
    """Run trial ``trial_id`` under lease ``token``; the exit code (see the module doc).

    remote: a ``RemoteTrial`` (``app.workers.executor``) when this runs in a Ray actor:
    answers arrive in its inbox, clips and checkpoints go into the database as well.
    """
    if remote is None:
        _die_with_parent()
    # (its niceness is the supervisor's to set: Settings.worker_nice above the server's)
    from app.core.version import code_version, tree_sha256
    from app.db import make_engine, make_sessionmaker
    from app.models import Trial, as_utc, utcnow
    from app.services.flow import is_current, prestart_next
    from app.workers.factory import load_factory
    from app.workers.look_ahead import look_ahead_for
    from app.workers.render_ahead import render_ahead, spare_core
    from app.workers.web_teacher import LeaseLost, WebTeacher

    sessions = make_sessionmaker(make_engine(settings.database_url))
    with sessions() as db:
        trial = db.get(Trial, trial_id)
        if trial is None or trial.worker_token != token:
            return 0
        # a done trial whose evaluation's worker died first: only that evaluation, again
        evaluation_only = trial.status == TrialStatus.DONE and bool(trial.evaluation_pending)
        if trial.status != TrialStatus.RUNNING and not evaluation_only:
            return 0
        spec = trial_spec(trial, settings)
        catch_rate = trial.participant.study.catch_rate or 0.0
        # T counts the participant's time on the trial: a trial started ahead (while its
        # participant reads the instructions or the previous trial's result) gets its
        # started_at when the participant arrives (flow.start / flow.advance)
        if trial.started_at is None and is_current(trial):
            trial.started_at = utcnow()
        if not evaluation_only:
            trial.code_version = code_version()
            trial.learner_seed = spec.seed
        trial.worker_pid = os.getpid()
        trial.worker_node = (remote.node if remote is not None else socket.gethostname())[:100]
        trial.heartbeat_at = utcnow()
        db.commit()

    factory = load_factory(settings.learner_factory)
    spec.checkpoint_dir.mkdir(parents=True, exist_ok=True)
    if remote is not None:  # resuming on another machine: the checkpoint from the database
        remote.restore_checkpoint(sessions, trial_id, spec.checkpoint_dir)
    if getattr(settings, "robot", ""):
        # sim.make builds a real task on the arm this setting names (sim.real)
        os.environ["DUALGUIDE_ROBOT"] = str(settings.robot)
    stop_watch = watch_robot_stop(robot_stop_file(settings))
    built: dict[str, Any] = {}  # the learner, whose pool render-ahead draws while idle
    teacher = WebTeacher(
        sessions,
        trial_id,
        token,
        settings.clips_dir,
        lambda: render_ahead(
            factory.renderer(spec), built.get("learner"), sessions, settings.render_ahead
        ),
        max_frames=settings.clip_max_frames,
        poll_s=settings.answer_poll_s,
        on_ask=None
        if remote is None
        else remote.checkpoint_saver(sessions, trial_id, spec.checkpoint_dir),
        inbox=None if remote is None else remote.inbox,
        clip_sink=None if remote is None else remote.store_clip,
        clip_cache=(settings.cache or True) if settings.clip_cache else None,
        clip_cache_salt=getattr(factory, "clip_cache_salt", lambda _task: None)(spec.task),
    )
    from sim.catalog import ALL_TASKS

    task_entry = ALL_TASKS.get(spec.task)
    if task_entry is not None and task_entry.real:
        teacher.robot_stopped = stop_watch
    if evaluation_only:
        return evaluate_again(sessions, trial_id, token, factory.build(spec, teacher))
    last = [0.0]

    def progress(info: dict[str, Any]) -> None:
        now = time.monotonic()
        if now - last[0] < 0.5:
            return
        last[0] = now
        with sessions() as db:
            teacher.check_lease(db)
            row = db.get(Trial, trial_id)
            row.steps_done = _steps_of(info, row.steps_done)
            row.heartbeat_at = utcnow()
            db.commit()

    try:
        learner = factory.build(spec, teacher)
        built["learner"] = learner
        teacher.catch = catch_plan(factory, spec, learner, catch_rate)
        teacher.look_ahead = look_ahead_for(
            learner,
            teacher,
            settings.clips_dir / str(trial_id) / "ahead",
            spare=spare_core(sessions),
            mode=settings.look_ahead,
        )
        result = learner.run(progress)
        if remote is not None:  # the final folder too (its step log ends after the last query)
            remote.checkpoint_saver(sessions, trial_id, spec.checkpoint_dir)(-1)
    except LeaseLost:
        return 0
    except Exception:
        if stop_watch.is_set():  # the experimenter's STOP ended this trial: not a crash
            with sessions() as db:
                row = db.get(Trial, trial_id)
                if row.worker_token == token:
                    row.status, row.worker_token = "paused", None
                    db.commit()
            print(f"trial {trial_id}: the robot was stopped by the experimenter; paused")
            return 0
        with sessions() as db:
            row = db.get(Trial, trial_id)
            row.error = traceback.format_exc()[-4000:]
            db.commit()
        traceback.print_exc()
        return 1
    with sessions() as db:
        row = db.get(Trial, trial_id)
        if row.worker_token != token:
            return 0
        row.steps_done = row.condition.budget
        row.final_return = result.final_return
        row.final_success = result.final_success
        row.theta = result.theta
        row.feature_names = result.feature_names
        row.finished_at = utcnow()
        row.status = TrialStatus.DONE
        row.error = None
        row.checkpoint_sha256 = tree_sha256(spec.checkpoint_dir)
        # on a real arm the evaluation drives the robot: one that is cut short is not
        # run again unattended (its metrics stay empty)
        real = task_entry is not None and task_entry.real
        row.evaluation_pending = result.evaluate is not None and not real
        started = as_utc(row.started_at) or row.finished_at
        print(f"trial {trial_id} done in {(row.finished_at - started).total_seconds():.1f} s")
        if settings.prestart:  # the next trial's robot starts while its result is read
            prestart_next(db, row)
        db.commit()
    if result.evaluate is not None:
        # on a real arm the evaluation drives the robot on its 200 ms grid: not niced
        evaluate_after_done(sessions, trial_id, token, result.evaluate, nice=not real)
    return 0


def evaluate_again(sessions: Any, trial_id: int, token: str, learner: Any) -> int:
    """The final evaluation of a done trial whose worker died before storing it: the
    learner is rebuilt from its final checkpoint (the evaluation is deterministic from it:
    ``EvaluativeLearner.evaluate_policy``). Exit code 0."""
    from app.models import Trial

    evaluate = getattr(learner, "evaluate", None)
    if evaluate is None:  # its guidance type has no evaluation to run
        with sessions() as db:
            row = db.get(Trial, trial_id)
            if row is not None and row.worker_token == token:
                row.evaluation_pending = False
                db.commit()
        return 0
    print(f"trial {trial_id}: running its final evaluation again (the first was cut short)")
    evaluate_after_done(sessions, trial_id, token, evaluate)
    return 0


#: Niceness added for the final evaluation: it runs after the participant has moved on, so
#: the answers and trial starts of the machine's participants come first.
EVALUATION_NICE_STEP = 9


def lower_priority(step: int) -> None:
    """Raise every thread's niceness by ``step`` (on Linux a niceness belongs to a thread:
    the torch, Mesa and watcher threads started earlier keep theirs otherwise)."""
    try:
        threads = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:  # not Linux
        threads = [0]
    for tid in threads:
        try:
            os.setpriority(os.PRIO_PROCESS, tid, os.getpriority(os.PRIO_PROCESS, tid) + step)
        except OSError:  # the thread ended meanwhile, or not permitted
            continue


def evaluate_after_done(
    sessions: Any, trial_id: int, token: str, evaluate: Any, nice: bool = True
) -> bool:
    """Run a done trial's final evaluation at a lower priority and store its metrics.

    The trial is already "done" (its participant sees the trial-done page, its next trial
    may start) with ``evaluation_pending`` set; the supervisor leaves a done trial's worker
    running until it exits, and runs the evaluation again in a new worker when this one
    dies before storing it (killed, the server stopped: ``Supervisor._start_evaluations``).
    An evaluation that raises leaves the metrics empty and the trial done (every answer and
    the checkpoint are stored already). Whether metrics were stored.
    nice: lower this process's priority first (not on a real arm: its steps keep time).
    """
    from app.models import Trial

    if nice:
        lower_priority(EVALUATION_NICE_STEP)
    try:
        final_return, final_success = evaluate()
    except Exception:
        traceback.print_exc()
        print(f"trial {trial_id}: the final evaluation failed; the trial stays done without it")
        final_return = final_success = None
        failed = True
    else:
        failed = False
    with sessions() as db:
        row = db.get(Trial, trial_id)
        if row is None or row.worker_token != token:
            return False
        # an evaluation that raised is not retried (it would raise again)
        row.final_return, row.final_success = final_return, final_success
        row.evaluation_pending = False
        db.commit()
    if failed:
        return False
    print(
        f"trial {trial_id}: final evaluation stored (return {final_return}, success {final_success})"
    )
    return True


def catch_plan(factory: Any, spec: Any, learner: Any, rate: float) -> Any:
    """The trial's catch plan (``app.workers.catch``), or None (no catch queries)."""
    if rate <= 0:
        return None
    make_source = getattr(factory, "catch_source", None)
    if make_source is None:
        print(f"catch queries off: learner factory {factory.__name__} has no catch_source")
        return None
    from app import guidance
    from app.workers.catch import CatchPlan

    kind = guidance.get(spec.guidance)
    if not kind.catch_queries:
        print(f"catch queries off: guidance type {kind.name} makes none")
        return None
    return CatchPlan(rate, spec.seed, kind.catch_query, lambda: make_source(spec, learner))


def robot_stop_file(settings: Any) -> Any:
    """The experimenter's STOP latch for the robot arm (``app.services.robot``)."""
    from app.services.robot import stop_file

    return stop_file(settings)


def watch_robot_stop(path: Any, period: float = 0.05) -> threading.Event:
    """A thread that stops this worker's arm while the STOP latch ``path`` exists.

    Every ``period`` it checks the file; while it is there every live real-task env of
    this process is stopped (``sim.real.tasks.stop_all``, once per env), so the study
    page's STOP reaches the arm within one 200 ms step. The returned event is set once
    the latch was seen.
    """
    fired = threading.Event()

    def watch() -> None:
        while True:
            if path.exists():
                fired.set()
                import sim.real.tasks as real_tasks

                real_tasks.stop_all()
            time.sleep(period)

    threading.Thread(target=watch, name="robot-stop", daemon=True).start()
    return fired


def trial_spec(trial: Any, settings: Any) -> Any:
    """The :class:`~app.contracts.spec.TrialSpec` of a stored trial (a ``Trial`` row).

    The condition's budget and parameters are those stored with it when the study was
    made (``app.services.studies.condition_params``).
    """
    from app.contracts.spec import TrialSpec
    from app.services.studies import condition_params, learner_seed

    cond, participant = trial.condition, trial.participant
    study = participant.study
    return TrialSpec(
        task=study.task,
        guidance=study.guidance,
        algo=cond.algo,
        budget=cond.budget,
        seed=learner_seed(study.seed, participant.number, trial.position),
        checkpoint_dir=settings.checkpoints_dir / str(trial.id),
        params=condition_params(cond),
        eval_episodes=settings.eval_episodes,
        pool_size=settings.preference_pool_size,
        pool_cache_dir=settings.cache,
    )


def _steps_of(info: dict[str, Any], default: int) -> int:
    for key in ("step", "steps", "num_timesteps", "queries"):
        if key in info:
            try:
                return int(info[key])
            except (TypeError, ValueError):
                break
    return default


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
