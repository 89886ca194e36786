"""The study's model, in plain Python (no Snakemake): what the workflow computes and where it lands.

- ``sweeps``: the one list of swept keys (with the config key each sets) and sweep points;
- ``names``: the variant grammar (``B@groups=8``), method stems and the labels of tables;
- ``model``: ``Study`` — products and their paths under a results root, comparisons, cost
  attribution and the arguments the workflow's rules pass on, from the validated config.

The workflow (``workflows/rules/common.smk``) builds one ``Study`` and calls it. This file
imports nothing, so a stage importing ``riverstudy.study.sweeps`` depends on that module
alone (its code digest, see ``riverstudy.io.provenance``).
"""
