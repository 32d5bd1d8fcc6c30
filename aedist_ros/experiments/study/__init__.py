"""The transfer study of ``docs/study_design.md`` as a job graph (ROS-free).

* :mod:`.stats` -- the design's statistics and decision rule;
* :mod:`.graph` -- jobs, the content-hash cache, direct and Ray executors, progress;
* :mod:`.arm_a` -- arm A (the point_goal positive control): job functions and graph;
* :mod:`.analysis` -- arm A's statistics from the job results and its generated report;
* :mod:`.cli` -- the ``study`` console script.

Arms B (Ant velocity on the reference Ant) and C (tensegrity inclines on the locomotion
experts) are defined in the design and wait for their sources (issues 14 and 15).
"""
