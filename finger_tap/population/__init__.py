"""Populations of subjects: the distribution of the maximum tapping frequency and which properties set it (ROS-free).

A parameter space file (:mod:`~finger_tap.population.space`) says which muscle and finger
properties vary; SALib samples subjects (:mod:`~finger_tap.population.sampling`); each subject's
maximum tapping frequency is located by bracketing and bisection (:mod:`~finger_tap.population.search`,
:mod:`~finger_tap.population.subject`), one Dask task per subject (:mod:`~finger_tap.population.runner`);
the table (:mod:`~finger_tap.population.table`), the sensitivity analysis
(:mod:`~finger_tap.population.analysis`), figures and POPULATION.md follow.
"""
