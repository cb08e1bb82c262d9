"""Which episode seeds each stage of the learning stack uses, so that none overlaps another.

A seed fixes an episode (object, placements, sensor noise) whatever the observation mode.
Evaluation (`tars evaluate policy --seed S`, the tests, the tables) uses seeds below
``TRAINING_FLOOR``; every training stage draws its episodes from its own block above it:

=====================  ==========================================================
seeds                  used by
=====================  ==========================================================
0 .. 9,999,999         evaluation: ``tars evaluate policy``, tests, tables
10,000,000 + ...       teacher training episodes: ``+ 100,000 * seed + k``
20,000,000 + k         scripted demonstrations put in a teacher's replay buffer
30,000,000 + k         a teacher's own evaluations while it trains (checkpoint choice)
40,000,000 + k         student (DAgger) collection episodes
45,000,000 + k         teacher episodes recorded to train an affordance network (VTA)
50,000,000 + k         a student's own evaluations while it trains (checkpoint choice)
=====================  ==========================================================
"""

from __future__ import annotations

TRAINING_FLOOR = 10_000_000
TEACHER_EPISODES = 10_000_000
TEACHER_RUN_STRIDE = 100_000  # episodes a teacher run may use per training seed
DEMONSTRATIONS = 20_000_000
TEACHER_EVALUATION = 30_000_000
STUDENT_COLLECTION = 40_000_000
AFFORDANCE_EPISODES = 45_000_000
STUDENT_EVALUATION = 50_000_000


def teacher_episode_seed(run_seed: int, episode: int) -> int:
    """The seed of training episode ``episode`` of the teacher run seeded ``run_seed``."""
    if not 0 <= episode < TEACHER_RUN_STRIDE:
        raise ValueError(f"episode: a teacher run has seeds for {TEACHER_RUN_STRIDE} episodes, got {episode}")
    return TEACHER_EPISODES + TEACHER_RUN_STRIDE * run_seed + episode


def check_evaluation_seed(seed: int, episodes: int) -> None:
    """Raise ``ValueError`` when evaluation seeds ``seed .. seed + episodes - 1`` reach a training block."""
    if seed < 0 or seed + episodes > TRAINING_FLOOR:
        raise ValueError(f"seed: evaluation seeds must lie in [0, {TRAINING_FLOOR}) (training uses the seeds "
                         f"above), got {seed} .. {seed + episodes - 1}")
