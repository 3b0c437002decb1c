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
#: The same for labelling with the covariances doubled (``widen`` 2): widening
#: raises every labelling's score, clutter's most (its parts lie far in the Gaussians' tails).
#: On the synthetic tuning walkers alone (`benchmarks/person_present.py --tune --widen 2`) the
#: rule is at its optimum from 5.05 to 6.05; but real people score lower than synthetic ones,
#: and on the development clips of real people (`benchmarks/widen_dev.py --person-threshold
#: none`: second clips of CMU 02, 03, 16, 131, 60, never the reported ones) 2.0% of the frames
#: fall below 5.05 and 6.4% below 5.55 (3.3% below 4.7 unwidened). The rule with the misses read
#: on those clips and the false alarms on the synthetic clutter is at its optimum at 5.05.
WIDENED_PERSON_THRESHOLD = 5.05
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
#: Factor by which labelling widens the triangles' covariances (`biomotion.label.model.widen_model`)
#: of every component but the side views' (within 15° of 0 or 180°); the view and scale are
#: still chosen with the fitted ones. 1 (the fitted model) by default: widening by 2 labels new
#: people better where a person is known to be in view, but it raises clutter's person scores
#: too, and no threshold kept both the real people of the development clips and the clutter of
#: `benchmarks/bench_label.py` on the right side (docs/MODEL.md, "Widening").
DEFAULT_WIDEN = 1.0


def person_threshold_for(widen: float) -> float:
    """The default person-present threshold (nats per part) for labelling widened by ``widen``.

    `DEFAULT_PERSON_THRESHOLD` at 1 and `WIDENED_PERSON_THRESHOLD` at 2, both tuned; other
    factors interpolate (or extrapolate) linearly in log ``widen``, not tuned.
    """
    return DEFAULT_PERSON_THRESHOLD + (WIDENED_PERSON_THRESHOLD - DEFAULT_PERSON_THRESHOLD) * math.log2(widen)
