"""The files and models that stages share, so no stage imports another to read them.

Each module is the one definition of a contract between a writer and its readers:

- `manifest`: the stimulus manifest render writes and the survey and analysis read;
- `responses`: the columns of the survey's responses export that analysis reads;
- `exclusion`: the exclusion rules the survey applies and analysis re-applies;
- `preferences`: the simulated participants' choice model (`draw_choices`: the survey's
  simulator and the offline export answer from it; the power study simulates with it).

contracts sits above spinestudy's core (errors, config, constants, study) and below
every stage; the import-linter contracts in pyproject.toml hold this.
"""
