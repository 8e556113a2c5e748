"""Ship the JSBSim agent ``data/agents/sac-jsbsim-level3.zip`` from a training run and
write its held-out evaluation beside every guidance baseline: the command line of
:mod:`fdm_explorer.studies.make_jsbsim_agent` (the pipeline runs this file; ``--help``)."""

import sys

from fdm_explorer.studies.make_jsbsim_agent import main

if __name__ == "__main__":
    sys.exit(main())
