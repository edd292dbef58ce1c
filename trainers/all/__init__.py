"""``touche train all``: one run folder that augments, trains, evaluates, exports and reports.

``settings`` (what a run is asked to do) and ``folder`` (the run folder's layout, its state
file, the runs of a folder) are torch-free, like ``report`` (``summary.json``,
``report.html``) and ``session`` (the Train page's model, which starts the run as a job):
the GUI process never imports torch (a contract in ``setup.cfg``). ``stages`` does each
stage (importing the trainers only inside them), ``run`` orders them, in parallel lanes where
the CPUs allow, and resumes a run from its last finished stage.
"""
