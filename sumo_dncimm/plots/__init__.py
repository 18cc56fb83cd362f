"""Figures (matplotlib, headless; PNG and SVG) from prediction logs and evaluations.

One module per figure family; ``sumo-dncimm plot KIND ...`` draws them:

* :mod:`.modes` — P(LK), P(LCL), P(LCR) against time for representative LK/LCL/LCR vehicles;
* :mod:`.ablation` — the true class's posterior of one lane change under the four variants;
* :mod:`.calibration` — context, Delta and r', base vs calibrated transition, posterior;
* :mod:`.confusion` — confusion matrices per horizon from a metrics JSON;
* :mod:`.sweep` — macro F1, robust prediction time and false alarms against density.

Representative cases are chosen by the written rules of :mod:`.cases`; every figure's
caption states the rule and what it picked.
"""
