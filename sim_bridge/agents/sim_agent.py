"""swarm-agent with the simulated radio between its peer subscription and its neighbour table.

    python -m sim_bridge.agents.sim_agent --config C --vehicle ID [agent options] [--loss P] \
        [--latency MS] [--jitter MS] [--seed N] [--radio-outage VID:START+DURATION ...]

Used by the multi-process swarm launcher; the flying agent (``swarm-agent``) has no radio model.
"""

from __future__ import annotations

import argparse
import sys

from sim_bridge.radio import LiveRadio, add_radio_overrides, radio_with_overrides
from swarm_agent import daemon
from swarm_agent.agent import check_peer_area_cells
from swarm_agent.config.agent_settings import AgentSettings


def build_parser() -> argparse.ArgumentParser:
    """swarm-agent's options (``swarm_agent.daemon.add_agent_arguments``) and the radio's."""
    parser = daemon.add_agent_arguments(argparse.ArgumentParser(prog="sim-agent", description=__doc__.splitlines()[0]))
    add_radio_overrides(parser)
    parser.add_argument("--radio-outage", action="append", default=[], type=outage, metavar="VID:START+DURATION",
                        help="vehicle VID's link is dead for DURATION s from START s after --mission-start: it "
                             "hears no peer and no peer hears it (swarm-sim run --fault cut:...)")
    return parser


def outage(text: str) -> tuple[int, float, float]:
    try:
        vid, _, window = text.partition(":")
        start, _, duration = window.partition("+")
        return int(vid), float(start), float(duration)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected VID:START+DURATION, e.g. 3:20+10") from None


def radio_for(scenario, vehicle_id, args) -> LiveRadio:
    params = radio_with_overrides(scenario.sections.get("radio", {}), args)
    epoch = args.mission_start or 0.0
    outages = [(vid, epoch + start, epoch + start + duration) for vid, start, duration in args.radio_outage]
    radio = LiveRadio(params, vehicle_id, scenario.geometry.comm_range_m, outages)
    check_peer_area_cells(scenario, AgentSettings.from_dict(scenario.sections.get("agent", {})), radio.range_m)
    return radio


def main(argv: list[str] | None = None) -> int:
    return daemon.serve(build_parser().parse_args(argv), peer_filter_factory=radio_for)


if __name__ == "__main__":
    sys.exit(main())
