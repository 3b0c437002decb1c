"""The labeller's default settings, in a module of their own.

The command line builds its options' help from these (``biomotion --help`` should not wait for
the labeller's compiled kernels to load); `biomotion.label.run` uses them as its defaults.
"""

import math

__all__ = ["DEFAULT_CHUNK", "DEFAULT_MAX_NODES", "DEFAULT_TIME_BUDGET", "DEFAULT_PERSON_THRESHOLD",
           "DEFAULT_PERSON_SMOOTH", "DEFAULT_TEMPORAL_FILE", "DEFAULT_TEMPORAL_STREAM",
           "DEFAULT_WIDEN", "WIDENED_PERSON_THRESHOLD", "person_threshold_for"]

#: Frames labelled together (sharing one view component and one scale estimate).
DEFAULT_CHUNK = 240
#: Search budget per frame, in DP runs (`biomotion.label.search.solve_frames`).
DEFAULT_MAX_NODES = 200
#: Search budget per frame, in seconds of wall time.
DEFAULT_TIME_BUDGET = 0.015
#: Person-present threshold, nats per part (`biomotion.label.search`): frames scoring below it
#: are judged to hold no person and labelled all missing. Set on the tuning walkers
#: (`benchmarks/person_present.py --tune`) as the threshold minimising the larger of the two
#: error rates, each over its target (1% of persons missed, 5% of clutter taken for a person);
#: that rule is at its optimum from 4.5 to 4.85 with the view-normalised score (the
#: presence-floor reference of `biomotion.label.search`), and the default is the middle.
DEFAULT_PERSON_THRESHOLD = 4.7
#: The same for labelling with the covariances doubled (``widen`` 2), for the widened score:
#: widening raises every labelling's score, clutter's most (its parts lie far in the Gaussians'
#: tails). With widening a frame is a person when the widened decision at this threshold or the
#: fitted model's at `DEFAULT_PERSON_THRESHOLD` says so (`biomotion.label.run.SequenceLabeller`
#: ``fitted_threshold``). Set as the lowest threshold at which that decision takes no more of
#: the synthetic tuning clutter for a person than the fitted model alone (`benchmarks/
#: person_present.py --tune --widen 2`: 0.09% from 5.35 up, 0.14% at 5.30). On the development
#: clips of real people (`benchmarks/widen_dev.py --widen 1,2 --person-threshold none`: second
#: clips of CMU 02, 03, 16, 131, 60, never the reported ones) it judges 1.6–1.8% of the frames
#: empty, against 3.3% for the fitted model at 4.7 and 4.0–4.9% for the widened score alone.
WIDENED_PERSON_THRESHOLD = 5.35
#: Half-width (frames) of the running median of the person score that the decision reads: a
#: person does not come and go from one frame to the next, one frame's score does. Chosen on
#: the tuning walkers (`benchmarks/person_present.py --tune`): a median of 5 frames took the
#: persons judged present from 99.40% to 100.00% and the clutter judged empty from 97.73% to
#: 99.86% at the default threshold; 3 to 25 frames did about as well.
DEFAULT_PERSON_SMOOTH = 2
#: The temporal mode of the command line when nothing is asked for: ``label`` (a whole file)
#: uses the votes of every other frame, ``run`` and ``batch`` (streaming) those of earlier
#: frames. Chosen on tuning videos (walks, happy walks, walks with turns and dances of seeds
#: 31, 32 and 61–63, from pixels): both lowered the mean label error modulo left/right of the
#: default model from 18.6% (off) to 14.6% (offline) and 15.6% (online) over 12 videos. The
#: library's own default stays "off", the paper's per-frame labelling.
DEFAULT_TEMPORAL_FILE = "offline"
DEFAULT_TEMPORAL_STREAM = "online"
#: Factor by which the command line's labelling (``label``, ``run``, ``batch``) widens the
#: triangles' covariances (`biomotion.label.model.widen_model`) of every component but the side
#: views' (within 15° of 0 or 180°); the view and scale are still chosen with the fitted ones, and
#: the person-present decision takes the fitted model's second opinion (`WIDENED_PERSON_THRESHOLD`).
#: The library's `SequenceLabeller` keeps 1, the fitted model (the paper's). Chosen on tuning
#: data (docs/MODEL.md, "Widening"): on the development clips of real people the error modulo
#: left/right went from 12.77% to 11.69%; on the tuning seeds (`benchmarks/any_view.py --tune`)
#: walk 61 2.34% → 2.38%, walk-turns 62 11.18% → 11.27%, dance 63 38.88% → 28.63%; the tuning
#: clutter was judged empty as often (99.91%), and `benchmarks/bench_label.py`'s mixed video
#: labelled at 900–902 frames/s against 848–1015 with 1 (one sitting).
DEFAULT_WIDEN = 2.0


def person_threshold_for(widen: float) -> float:
    """The default person-present threshold (nats per part) for labelling widened by ``widen``.

    `DEFAULT_PERSON_THRESHOLD` at 1 and `WIDENED_PERSON_THRESHOLD` at 2, both tuned; other
    factors interpolate (or extrapolate) linearly in log ``widen``, not tuned.
    """
    return DEFAULT_PERSON_THRESHOLD + (WIDENED_PERSON_THRESHOLD - DEFAULT_PERSON_THRESHOLD) * math.log2(widen)
