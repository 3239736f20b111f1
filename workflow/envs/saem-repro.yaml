# Software environment of every rule, used only with `snakemake --sdm conda`
# (by default the rules run in the environment Snakemake itself runs in, where the
# README's `pip install -e ".[dev]"` has put the package). The pip entry installs this
# repository; conda resolves the relative path from this file's folder.
channels:
  - conda-forge
dependencies:
  - python=3.11
  - pip
  - pip:
      - -e ../..
