"""The event-level figures of a detector (analysis.event_metrics) against a hand-counted sequence."""

import numpy as np

from rcnav.analysis.event_metrics import event_figures, mean_event_figures


def test_event_figures_count_detections_false_alarms_and_traverses():
    truth = np.array([0, 2, 2, 0, 0, 0, 1, 1, 0, 0, 4, 4, 0])
    pred = np.array([0, 0, 0, 2, 0, 3, 0, 0, 0, 0, 4, 0, 0])
    f = event_figures(truth, pred)
    # event 2 detected one sample after its run, event 1 missed, event 4 detected; the 3 is a false alarm
    assert f == {"events": 3, "detected": 2, "false_alarms": 1, "traverses": 2}


def test_mean_event_figures_average_over_reservoirs():
    truth = np.array([0, 2, 2, 0, 0, 4, 4, 0])
    pred = np.array([[0, 2, 2, 0, 0, 4, 4, 0], [0, 0, 0, 0, 1, 0, 0, 0]])
    m = mean_event_figures(truth, pred)
    # the first detects both events with no false alarm; the second detects none and raises one
    assert m["detected_fraction"] == 0.5 and m["false_alarms_per_traverse"] == 0.25
