"""The comparison of the controllers: scenarios, campaigns, table, figures.

>>> from fsigc.experiments import run_campaign, aggregate, format_table
>>> res = run_campaign("sinusoid", ["pid", "igc-mpc"], seeds=3, duration=10.0)  # doctest: +SKIP
>>> print(format_table(aggregate(res.runs)))  # doctest: +SKIP

The command line is ``fsigc compare`` (:mod:`fsigc.cli.compare`).
"""

from fsigc.experiments.campaign import (
    DEFAULT_CONTROLLERS,
    CampaignError,
    CampaignResult,
    MissingWeightsError,
    RunRecord,
    check_weights,
    controller_counters,
    resolve_seeds,
    run_campaign,
)
from fsigc.experiments.output import (
    campaign_summary,
    campaign_title,
    format_campaign,
    write_campaign,
)
from fsigc.experiments.scenarios import (
    SCENARIOS,
    Scenario,
    ScenarioError,
    get_scenario,
    list_scenarios,
)
from fsigc.experiments.table import (
    COUNTERS,
    DISPLAY_NAMES,
    QUANTITIES,
    aggregate,
    format_table,
    run_quantities,
    write_runs,
    write_table,
)

__all__ = [
    "COUNTERS",
    "DEFAULT_CONTROLLERS",
    "DISPLAY_NAMES",
    "QUANTITIES",
    "SCENARIOS",
    "CampaignError",
    "CampaignResult",
    "MissingWeightsError",
    "RunRecord",
    "Scenario",
    "ScenarioError",
    "aggregate",
    "campaign_summary",
    "campaign_title",
    "check_weights",
    "controller_counters",
    "format_campaign",
    "format_table",
    "get_scenario",
    "list_scenarios",
    "resolve_seeds",
    "run_campaign",
    "run_quantities",
    "write_campaign",
    "write_runs",
    "write_table",
]
