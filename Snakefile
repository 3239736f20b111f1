# Replication workflow for Vlassis & Toussaint (2009). Run: snakemake --cores 2
# Layout follows the Snakemake workflow catalog: config/ (user configurations; config/test/
# the test suite's), workflow/rules, workflow/schemas, workflow/scripts, workflow/report.
# All outputs are written atomically by the package's code.
from snakemake.utils import min_version, validate

min_version("8.0")


configfile: "config/config.yaml"


from saem_repro.workflow_config import (
    check_config,
    check_resource_rules,
    check_schema,
    coerce_config,
    output_dirs,
    resolve_profile,
    run_targets,
)

SCHEMA = "workflow/schemas/config.schema.yaml"
coerce_config(config)  # --config values arrive as strings: seeds='[0,1,2]', iterations=50
check_schema(config, SCHEMA)  # one-line message naming the key
validate(config, SCHEMA)  # the same schema; also fills in its defaults
check_config(config)
# Non-default configurations write under results/<profile>/ and figures/<profile>/.
PROFILE = resolve_profile(config, "config/config.yaml", SCHEMA)
RESULTS, FIGDIR, LOGS = output_dirs(PROFILE)

# Shell rules call `python -m saem_repro`, the `python` on the rule's PATH: the rule's conda
# env under --sdm conda, otherwise the active environment (where the README installs the
# package). No fixed interpreter path, so the declared environment is never bypassed.


report: "workflow/report/workflow.rst"


include: "workflow/rules/common.smk"
include: "workflow/rules/models.smk"
include: "workflow/rules/runs.smk"
include: "workflow/rules/aggregate.smk"
include: "workflow/rules/report.smk"
include: "workflow/rules/analysis.smk"
include: "workflow/rules/fsc.smk"
include: "workflow/rules/beyond.smk"
include: "workflow/rules/deep.smk"

check_resource_rules(config, [r.name for r in workflow.rules])  # a typo in resources.rules


rule all:
    default_target: True
    input:
        f"{RESULTS}/curves.csv",
        f"{RESULTS}/final.csv",
        f"{RESULTS}/final.md",
        f"{RESULTS}/reference_values.csv",
        f"{RESULTS}/theorem1.csv",
        f"{RESULTS}/theorem1.md",
        f"{RESULTS}/theorem1.tex",
        f"{RESULTS}/claims.csv",
        f"{RESULTS}/summary.md",
        f"{RESULTS}/provenance.json",
        expand(f"{FIGDIR}/{{fig}}.{{ext}}", fig=FIGURES, ext=("pdf", "png")),
