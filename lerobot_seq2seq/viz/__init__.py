"""The replay viewer's library (`seq2seq-replay`, `seq2seq-demo`'s last stage; docs/replay.md): what an
episode is and how it is drawn in rerun. The command (`lerobot_seq2seq/scripts/replay.py`) parses and
prints; what it runs lives here.

- `trace`: one episode to replay (`Trace`: what the robot felt and did; `Belief`: what a policy thought;
  `SceneTrack`: the task's scene and the tool), from a recorded dataset episode (`trace_from_dataset`, the
  policy's belief on it: `belief_on_recording`) or a live rollout (`trace_from_rollout`, with its contacts:
  `contacts_world`); `SceneModel` reads and places a task's geometry.
- `rerun_log`: the rerun side: the lazy import (`import_rerun`), the default layout (`make_blueprint`), the
  entities of a trace (`log_trace`) and where the recording goes (`Output`, `send`).

Nothing heavy is imported at import time: rerun where a recording is made, torch where a policy runs.
"""
