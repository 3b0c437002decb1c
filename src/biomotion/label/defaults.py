"""The labeller's default settings, in a module of their own.

The command line builds its options' help from these (``biomotion --help`` should not wait for
the labeller's compiled kernels to load); `biomotion.label.run` uses them as its defaults.
"""

__all__ = ["DEFAULT_CHUNK", "DEFAULT_MAX_NODES", "DEFAULT_TIME_BUDGET", "DEFAULT_PERSON_THRESHOLD",
           "DEFAULT_PERSON_SMOOTH", "DEFAULT_TEMPORAL_FILE", "DEFAULT_TEMPORAL_STREAM"]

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
