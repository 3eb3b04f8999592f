"""swarm-sim: batch runs, campaigns, swarm runs, parameter checks and parameter design."""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
from pathlib import Path

from sim_bridge.firmware.process import DEFAULTS_ENV, SITL_ENV, FirmwareError
from sim_bridge.output.run_index import INDEX_NAME
from sim_bridge.radio import add_radio_overrides, radio_with_overrides
from sim_bridge.swarm.options import AUTOPILOTS, SwarmOptions
from sim_bridge.view.command import add_server_arguments, add_view_parser
from swarm_agent.config.errors import ConfigError
from swarm_agent.core.params import HEADING_LAWS
from swarm_agent.exit_codes import (
    EXIT_CONFIG,
    EXIT_INTERRUPTED,
    EXIT_NOT_READY,
    EXIT_OK,
    EXIT_PROCESS_FAILED,
    EXIT_SEPARATION_VIOLATION,
    EXIT_SOAK_UNHEALTHY,
    run_subcommand,
)


def _stop_on_sigterm() -> None:
    """SIGTERM (a ``kill``, a scheduler's or a CI's stop) ends a swarm run as Ctrl-C does: every
    process stopped, what was recorded written, exit 130. Left to Python's default the launcher
    died alone, and its SITLs and agents, each in a session of its own, flew on."""
    def interrupt(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, interrupt)


def cmd_batch(args) -> int:
    from sim_bridge.batch.simulate import simulate
    from sim_bridge.output.run_files import write_run_output
    from swarm_agent.config.scenario import initial_state, load_scenario

    scenario = load_scenario(args.config, args.set)
    scenario.require_file_tracks("swarm-sim batch")
    _print_warnings([*scenario.warnings, *initial_state(scenario).warnings], sys.stderr)
    radio = radio_with_overrides(scenario.sections.get("radio", {}), args)
    result = simulate(
        scenario,
        duration_s=args.duration,
        dt_s=args.dt,
        radio=radio,
        record_every_s=args.record_every,
        progress=not args.no_progress,
    )
    metrics = write_run_output(result.record, args.out, plots=not args.no_plots, **_intruders_judged(scenario))
    print(_summary(metrics, Path(args.out)))
    violated = metrics["separation_violations"] or metrics["aux_violations"]
    return EXIT_SEPARATION_VIOLATION if violated else EXIT_OK


def cmd_campaign(args) -> int:
    from sim_bridge.campaign.campaign import CampaignOptions, run_campaign
    from sim_bridge.campaign.spec import load_spec

    spec = load_spec(args.spec, args.set)
    options = CampaignOptions(Path(args.out), encounters=args.encounters, seed=args.seed, workers=args.workers,
                              progress=None if args.no_progress else sys.stderr, backend=args.backend,
                              scheduler=args.scheduler)
    s = run_campaign(spec, args.spec, options)
    live = s["liveness"]
    print(f"{s['encounters']} encounters, {s['aircraft_hours']:.0f} aircraft-hours in {s['wall_s']:.0f} s: "
          f"{s['separation_losses']['encounters']} separation losses (95 % upper bound "
          f"{100 * s['separation_losses']['upper_95']:.3g} %), {s['deadlocks']['encounters']} deadlocks "
          f"({live['deadlocks']['encounters']} of the {live['encounters']} on tracks clear at the end), "
          f"{s['excursions']['aircraft']} excursions beyond r_B; {args.out}/{INDEX_NAME}")
    return EXIT_SEPARATION_VIOLATION if s["separation_losses"]["encounters"] else EXIT_OK


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not value > 0.0 or not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"a number > 0, got {text!r}")
    return value


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"an integer >= 1, got {text!r}")
    return value


def cmd_run(args) -> int:
    from sim_bridge.firmware.process import (BringUpRefused, BringUpTimeout, FirmwareNotFound, FirmwareOptions,
                                               check_firmware)
    from sim_bridge.output.run_files import write_run_output
    from sim_bridge.swarm.faults import check_faults, parse_fault
    from sim_bridge.swarm.launcher import LATE_READY_S, NotReady, SwarmRun
    from sim_bridge.swarm.processes import ProcessFailed
    from sim_bridge.view.command import RunView
    from swarm_agent.config.scenario import initial_state, load_scenario

    _stop_on_sigterm()
    scenario = load_scenario(args.config, args.set)
    scenario.require_file_tracks("swarm-sim run")
    initial = initial_state(scenario)  # refuse before starting anything
    faults = [parse_fault(spec, [v.id for v in scenario.vehicles]) for spec in args.fault]
    check_faults(faults, router=args.zenoh_router is not None,
                 duration_s=args.duration if args.duration is not None else scenario.duration_s,
                 agents_per_process=args.agents_per_process)
    if args.agents_per_process > 1 and (args.zenoh_router or "").startswith("tls/"):
        raise ConfigError(["--agents-per-process: one agent per process behind a tls/ router, whose access "
                           "control grants each vehicle's certificate its own keys only"], "swarm run")
    options = SwarmOptions(
        out_dir=Path(args.out), speedup=args.speedup, duration_s=args.duration, loss=args.loss,
        latency_ms=args.latency, jitter_ms=args.jitter, seed=args.seed,
        ready_timeout_s=args.ready_timeout, lead_s=args.lead, progress=not args.no_progress,
        aircraft_per_sitl=args.aircraft_per_sitl,
        agents_per_process=args.agents_per_process,
        autopilot=args.autopilot, arduplane=Path(args.arduplane) if args.arduplane else None,
        zenoh_router=_router_endpoint(args.zenoh_router), faults=tuple(faults),
        backend=args.backend, scheduler=args.scheduler, nodes=args.nodes, launcher_silence_s=args.launcher_silence,
        mavlink_signing=args.mavlink_signing,
    )
    if args.backend == "local" and (args.scheduler, args.nodes, args.launcher_silence) != (None, None, None):
        raise ConfigError(["--scheduler, --nodes, --launcher-silence: for --backend dask only"], "swarm run")
    if args.backend == "dask":
        from sim_bridge.cluster.run import ClusterRun as Run
    else:
        Run = SwarmRun
    with Run(Path(args.config), scenario, options, overrides=args.set) as run, RunView(args) as view:
        if run.autopilot == "arduplane":
            if options.arduplane is None:
                raise ConfigError(["--arduplane: the ArduPlane SITL executable is needed for autopilot 'arduplane' "
                                   f"(or set {SITL_ENV})"], "swarm run")
            try:
                check_firmware(FirmwareOptions(options.arduplane))
            except FirmwareNotFound as exc:
                raise ConfigError([f"--arduplane: {exc}"], "swarm run") from None
        _print_warnings([*scenario.warnings, *initial.warnings, *run.warnings], sys.stderr)
        try:
            run.start()
            view.attach(run)
            run.wait_ready()
        except KeyboardInterrupt:
            print("interrupted before the swarm was ready: stopping every process", file=sys.stderr)
            return EXIT_INTERRUPTED
        except (NotReady, ProcessFailed, FirmwareError) as exc:
            print(f"error: {exc}\n(process logs in {Path(args.out) / 'logs'})", file=sys.stderr)
            not_ready = isinstance(exc, NotReady) or isinstance(getattr(exc, "cause", exc), (BringUpTimeout, BringUpRefused))
            return EXIT_NOT_READY if not_ready else EXIT_PROCESS_FAILED
        print(f"swarm ready: {len(scenario.vehicles)} aircraft, flying {run.duration_s:g} s at x{args.speedup:g}",
              file=sys.stderr, flush=True)
        if run.ready_late_s > LATE_READY_S:
            print(f"warning: the swarm was ready {run.ready_late_s:.1f} s of wall time after simulated time 0, its "
                  f"aircraft flying uncommanded until then: give its processes a longer --lead than "
                  f"{options.lead_s:g} s", file=sys.stderr)
        try:
            run.fly()
            code = EXIT_PROCESS_FAILED if run.failures else None
        except ProcessFailed as exc:  # a SITL died: the run ends here, with what was recorded
            print(f"error: {exc}", file=sys.stderr)
            code = EXIT_PROCESS_FAILED
        except KeyboardInterrupt:  # Ctrl-C: every child is stopped on the way out, then report
            print("interrupted: stopping every process, writing what was recorded", file=sys.stderr)
            code = EXIT_INTERRUPTED
        record = run.record()
        fault_report = run.injector.report() if run.injector else None
    if fault_report is not None:  # before the run output, so that index.html links it
        (Path(args.out) / "faults.json").write_text(json.dumps(fault_report, indent=2))
    metrics = write_run_output(record, args.out, plots=not args.no_plots, **_intruders_judged(scenario))
    print(_summary(metrics, Path(args.out)))
    if fault_report is not None:
        for f in fault_report:
            recovery = "no recovery" if f["recovery_s"] is None else f"recovered in {f['recovery_s']:.1f} s"
            applied = "never applied" if f["applied_s"] is None else f"applied at {f['applied_s']:.1f} s"
            print(f"  fault {f['spec']}: {applied}, {recovery}")
    if code is not None:
        return code
    violated = metrics["separation_violations"] or metrics["aux_violations"]
    return EXIT_SEPARATION_VIOLATION if violated else EXIT_OK


def cmd_soak(args) -> int:
    from sim_bridge.swarm.launcher import NotReady
    from sim_bridge.swarm.processes import ProcessFailed
    from sim_bridge.swarm.soak import SoakSettings, fly_soak
    from swarm_agent.config.scenario import initial_state, load_scenario

    _stop_on_sigterm()
    scenario = load_scenario(args.config, args.set)
    scenario.require_file_tracks("swarm-sim soak")
    initial = initial_state(scenario)
    settings = SoakSettings(hours=args.hours, faults_per_min=args.faults, seed=args.seed or 0)
    options = SwarmOptions(out_dir=Path(args.out), speedup=args.speedup, loss=args.loss, latency_ms=args.latency,
                           jitter_ms=args.jitter, seed=args.seed, ready_timeout_s=args.ready_timeout,
                           progress=not args.no_progress, aircraft_per_sitl=args.aircraft_per_sitl,
                           agents_per_process=args.agents_per_process, zenoh_router=_router_endpoint(args.zenoh_router))
    try:
        report, metrics = fly_soak(Path(args.config), scenario, options, settings, args.set, plots=not args.no_plots,
                                   warn=lambda run_warnings: _print_warnings(
                                       [*scenario.warnings, *initial.warnings, *run_warnings], sys.stderr))
    except (NotReady, ProcessFailed) as exc:
        print(f"error: {exc}\n(process logs in {Path(args.out) / 'logs'})", file=sys.stderr)
        return EXIT_NOT_READY if isinstance(exc, NotReady) else EXIT_PROCESS_FAILED
    except KeyboardInterrupt:
        print("interrupted: every process stopped", file=sys.stderr)
        return EXIT_INTERRUPTED
    print(_soak_summary(report, Path(args.out)))
    dl = report["deadlines"]
    if dl["host_behind"]:
        print(f"warning: the agents missed {dl['missed']} of {dl['ticks']} deadlines: this host did not keep "
              f"x{args.speedup:g}, and what the soak found may be the host's; fly it at a lower --speedup",
              file=sys.stderr)
    if report["separation"]["separation_violations"]:  # auxiliaries may meet while faults cut links: reported only
        return EXIT_SEPARATION_VIOLATION
    if report["failed"]:
        return EXIT_PROCESS_FAILED
    return EXIT_SOAK_UNHEALTHY if report["grew"] or report["recovery_s"]["unrecovered"] else EXIT_OK


def _soak_summary(r: dict, out: Path) -> str:
    rec, sep, dl = r["recovery_s"], r["separation"], r["deadlines"]
    kinds = ", ".join(f"{n} {k}" for k, n in r["faults"]["by_kind"].items()) or "none"

    def seconds(x):
        return "n/a" if x is None else f"{x:.1f} s"

    lines = [
        f"soak: {r['simulated_s']:.0f} s simulated, {r['aircraft_hours']:.2f} aircraft-hours, "
        f"{r['faults']['applied']} faults ({kinds})",
        f"  recovery p50 {seconds(rec['p50'])}, p95 {seconds(rec['p95'])}, max {seconds(rec['max'])}; "
        f"never recovered: {', '.join(rec['unrecovered']) or 'none'}",
        f"  min vehicle distance {sep['min_vehicle_distance_m']:.2f} m, violations {sep['separation_violations']} / "
        f"{sep['aux_violations']}; deadlines missed {dl['missed']} of {dl['ticks']} ticks",
        f"  processes judged {sum(p['judged'] for p in r['processes'])} of {len(r['processes'])}, grew: "
        f"{', '.join(r['grew']) or 'none'}; died of their own accord: {', '.join(r['failed']) or 'none'}",
        f"  written to {out}/ (soak.json, faults.json, metrics.json)",
    ]
    return "\n".join(lines)


def _intruders_judged(scenario) -> dict:
    """``write_run_output``'s intruder arguments: the scenario's ``[[intruders]]`` and r_I."""
    if not scenario.intruders:
        return {}
    from swarm_agent.core.traffic import TrafficSettings

    traffic = TrafficSettings.from_dict(dict(scenario.sections.get("traffic", {})))
    return {"intruders": scenario.intruders, "intruder_safe_distance_m": traffic.safe_distance_for(scenario.geometry)}


def _router_endpoint(endpoint: str | None) -> str | None:
    """``--zenoh-router``: a TCP or TLS endpoint with a host and a port."""
    from swarm_agent.config.zenoh_settings import ZenohSettings, ZenohSettingsError

    if endpoint is None:
        return None
    try:
        ZenohSettings(mode="client", connect=(endpoint,))
    except ZenohSettingsError as exc:
        raise ConfigError([f"--zenoh-router: {exc}"], "swarm run") from None
    if not endpoint.startswith(("tcp/", "tls/")):
        raise ConfigError([f"--zenoh-router: {endpoint!r}: a tcp/<host>:<port> or tls/<host>:<port> endpoint"],
                          "swarm run")
    return endpoint


def _summary(m: dict, out: Path) -> str:
    p = m["params"]

    def metres(x):
        return "n/a (no pair)" if x is None else f"{x:.2f} m"

    c = m["conflicts"]
    conflicts = "none"
    if c:
        conflicts = f"from {c[0]['start_s']:.1f} s to {c[-1]['end_s']:.1f} s ({len(c)} conflict(s) inside h_alpha)"
    lines = [
        f"{m['scenario']} ({m['mode']}): {m['duration_s']:.1f} s simulated in {m['wall_time_s']:.2f} s "
        f"(x{m['realtime_factor']:.0f} real time)",
        f"  min vehicle distance {metres(m['min_vehicle_distance_m'])} (r = {p['r_m']} m), "
        f"min auxiliary distance {metres(m['min_aux_distance_m'])} (r_alpha = {p['r_alpha_m']} m), "
        f"violations {m['separation_violations']} / {m['aux_violations']}",
        f"  conflicts: {conflicts}",
        f"  converged: {sum(v['converged'] for v in m['vehicles'])}/{len(m['vehicles'])}, "
        f"worst final tracking error {max(v['final_tracking_error_m'] for v in m['vehicles']):.2f} m",
        f"  written to {out}/: open {out / INDEX_NAME} for the metrics and figures",
    ]
    return "\n".join(lines)


def cmd_check(args) -> int:
    from sim_bridge.batch.engine import batch_conditions
    from sim_bridge.batch.simulate import batch_model, margin_settings
    from sim_bridge.radio import RadioParams
    from sim_bridge.swarm.options import swarm_sections
    from swarm_agent.config.scenario import initial_state, load_scenario
    from swarm_agent.core.margins import check_margins, margins

    scenario = load_scenario(args.config, args.set)
    initial = initial_state(scenario)
    sections = swarm_sections(scenario)
    margin = margin_settings(scenario)
    radio = RadioParams.from_dict(dict(scenario.sections.get("radio", {})))
    found = margins(scenario.geometry, scenario.gains(),
                    batch_conditions(scenario.step_s, batch_model(scenario), radio, margin), scenario.heading_law)
    if margin.apply and check_margins(found):
        raise ConfigError(check_margins(found), f"{args.config} [margins]")
    print(f"{args.config}: {scenario.name}, {len(scenario.vehicles)} vehicles, accepted")
    print(f"margins of a batch run at its step, [batch] and [radio] (docs/controller.md §10), "
          f"{'applied' if margin.apply else 'not applied ([margins] apply = false)'}:")
    print("\n".join(found.report(scenario.geometry)))
    _print_warnings([*scenario.warnings, *initial.warnings, *sections.warnings], sys.stdout, every=True)
    return EXIT_OK


def _print_warnings(warnings, stream, every: bool = False) -> None:
    """All warnings with ``every``; otherwise the first of each rule and a count."""
    by_rule: dict[str, list] = {}
    for w in warnings:
        by_rule.setdefault(w.rule, []).append(w)
    for rule, items in by_rule.items():
        for w in items if every else items[:1]:
            print(f"warning: {w}", file=stream)
        if not every and len(items) > 1:
            print(f"warning: [{rule}] ... and {len(items) - 1} more (swarm-sim check lists them)", file=stream)


def cmd_design(args) -> int:
    from swarm_agent.core.design import AircraftLimits, DesignError, design_swarm
    from swarm_agent.core.margins import Conditions, check_margins, margins
    from swarm_agent.core.params import ControlGains

    conditions = None
    if args.control_rate is not None:
        conditions = Conditions(1.0 / args.control_rate, args.turn_response, 0.0, args.peer_age)
    try:
        aircraft = [AircraftLimits.parse(spec) for spec in args.aircraft]
        design = design_swarm(
            aircraft, comm_range_m=args.range, safe_distance_m=args.safe_distance,
            heading_gain_fraction=args.heading_gain_fraction, wind_m_s=args.wind, margin_conditions=conditions,
            heading_law=args.heading_law,
        )
    except DesignError as exc:
        print(f"design impossible: {exc}", file=sys.stderr)
        return EXIT_CONFIG
    print(design.report())
    if args.control_rate is not None:
        found = margins(design.geometry, ControlGains.of(list(design.vehicle_types.values())), conditions,
                        design.heading_law)
        print(f"Margins at {args.control_rate:g} Hz, a {args.turn_response:g} s turn response and peer states up to "
              f"{args.peer_age:g} s old ([margins] apply = true; docs/controller.md §10):")
        print("\n".join(found.report(design.geometry)))
        for problem in check_margins(found):
            print(f"design impossible with these margins: {problem}", file=sys.stderr)
            return EXIT_CONFIG
    if args.toml:
        Path(args.toml).write_text(design.to_toml())
        print(f"parameters written to {args.toml}")
    if args.json:
        print(json.dumps(design.as_dict(), indent=2))
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="swarm-sim", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    batch = sub.add_parser("batch", help="in-process simulation of a scenario")
    batch.add_argument("config", help="scenario TOML, e.g. config/paper8.toml")
    batch.add_argument("--out", required=True, help="output directory")
    batch.add_argument("--duration", type=float, help="simulated seconds (default: the scenario's)")
    batch.add_argument("--dt", type=float, help="integration step in s (default: the scenario's)")
    batch.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                       help="override a scenario value, e.g. swarm.h_alpha_m=21 (repeatable)")
    add_radio_overrides(batch)
    batch.add_argument("--record-every", type=float, default=0.1, help="sample period of the time series, s")
    batch.add_argument("--no-progress", action="store_true", help="no progress bar")
    batch.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    batch.set_defaults(func=cmd_batch)

    campaign = sub.add_parser("campaign", help="thousands of random encounters: safety and liveness figures")
    campaign.add_argument("spec", help="campaign TOML, e.g. config/campaign/paper_types.toml")
    campaign.add_argument("--out", required=True, help="output directory")
    campaign.add_argument("--encounters", type=_positive_int, default=1000, help="how many (default 1000)")
    campaign.add_argument("--seed", type=int, default=0, help="the same seed draws the same encounters (default 0)")
    campaign.add_argument("--workers", type=int, default=0, help="local worker processes (default: one per core)")
    campaign.add_argument("--backend", choices=("local", "dask"), default="local",
                          help="local: a process pool; dask: a Dask cluster (--scheduler, or a local one of --workers)")
    campaign.add_argument("--scheduler", metavar="ADDRESS", help="dask: a running scheduler, e.g. tcp://10.0.0.5:8786")
    campaign.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                          help="override a spec value, e.g. radio.latency_s=0.2 (repeatable)")
    campaign.add_argument("--no-progress", action="store_true", help="no progress lines")
    campaign.set_defaults(func=cmd_campaign)

    run = sub.add_parser("run", help="multi-process swarm: one SITL and one agent per aircraft")
    run.add_argument("config")
    run.add_argument("--out", required=True)
    run.add_argument("--speedup", type=float, default=1.0, help="simulated seconds per wall second")
    run.add_argument("--duration", type=float, help="simulated seconds (default: the scenario's)")
    run.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    add_radio_overrides(run)
    run.add_argument("--ready-timeout", type=float, default=60.0, help="wall seconds to get every aircraft ready")
    run.add_argument("--lead", type=_positive_float, default=SwarmOptions.lead_s, metavar="S",
                     help=f"wall seconds from launch to simulated time 0, for every process to start (default "
                          f"{SwarmOptions.lead_s:g}; more for a large swarm or a loaded host)")
    run.add_argument("--aircraft-per-sitl", type=_positive_int, default=1, metavar="K",
                     help="aircraft of one speed sharing a SITL process, each on its own MAVLink endpoint "
                          "(default 1: a SITL process per aircraft, as with ArduPilot's SITL)")
    run.add_argument("--agents-per-process", type=_positive_int, default=1, metavar="K",
                     help="agents sharing a process, a Zenoh session and a thread, each with its own MAVLink "
                          "link, neighbour table and state (default 1: a swarm-agent process per aircraft)")
    run.add_argument("--autopilot", choices=AUTOPILOTS,
                     help="who flies the aircraft: our SITL or the real ArduPlane SITL firmware (default: the "
                          "scenario's [sitl] autopilot, else ours)")
    run.add_argument("--arduplane", default=os.environ.get(SITL_ENV), metavar="PATH",
                     help=f"an ArduPlane 4.6.x SITL executable (default: ${SITL_ENV}); its model's defaults "
                          f"(plane.parm) are ${DEFAULTS_ENV}, else the plane.parm beside it")
    run.add_argument("--no-mavlink-signing", dest="mavlink_signing", action="store_false",
                     help="leave every agent's MAVLink link unsigned (by default each aircraft's autopilot and agent "
                          "get a key of their own for the run, and the autopilot refuses unsigned commands)")
    run.add_argument("--zenoh-router", metavar="ENDPOINT",
                     help="start a router listening here and make every session its client, as across hosts, so "
                          "that other sessions can attach (tcp/127.0.0.1:7447; tls/...: mutual TLS and access "
                          "control with credentials made for the run)")
    run.add_argument("--fault", action="append", default=[], metavar="KIND:TARGET@TIME[+DURATION]",
                     help="inject a fault at a simulated time (repeatable): kill:agent-3@20, kill:sitl-3@20, "
                          "freeze:agent-3@20+10, freeze:sitl-3@20+2, cut:agent-3@20+10 (its peer link), "
                          "restart:router@20 (with --zenoh-router), starve:core@20+10, skew:sitl-3@20+10=5 "
                          "(its clock 5 s off)")
    run.add_argument("--backend", choices=("local", "dask"), default="local",
                     help="local: every process on this machine; dask: on a Dask cluster's workers (docs/cluster.md)")
    run.add_argument("--scheduler", metavar="ADDRESS",
                     help="dask: a running scheduler, e.g. tcp://10.0.0.5:8786 (default: a local cluster of --nodes)")
    run.add_argument("--nodes", type=_positive_int, metavar="N",
                     help="dask: how many workers fly aircraft (default: every worker; a local cluster has 2)")
    run.add_argument("--launcher-silence", type=float, metavar="S",
                     help="dask: wall seconds a node flies on without the launcher's heartbeat before it stops its "
                          "aircraft (default 30)")
    run.add_argument("--no-progress", action="store_true")
    run.add_argument("--no-plots", action="store_true")
    run.add_argument("--view", action="store_true", help="serve a live page of the swarm (docs/view.md)")
    add_server_arguments(run, prefix="view-")
    run.set_defaults(func=cmd_run)

    soak = sub.add_parser("soak", help="a long swarm run under random faults: separation, recoveries, leaks")
    soak.add_argument("config", help="a scenario whose tracks keep the swarm meeting, e.g. config/loop8.toml")
    soak.add_argument("--out", required=True)
    soak.add_argument("--hours", type=float, required=True, help="simulated hours")
    soak.add_argument("--faults", type=float, default=2.0, metavar="RATE",
                      help="faults a simulated minute on average (default 2: one every 30 s)")
    soak.add_argument("--speedup", type=float, default=1.0, help="simulated seconds per wall second")
    soak.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    add_radio_overrides(soak)  # its --seed also draws the fault schedule (default 0)
    soak.add_argument("--ready-timeout", type=float, default=60.0, help="wall seconds to get every aircraft ready")
    soak.add_argument("--aircraft-per-sitl", type=_positive_int, default=1, metavar="K")
    soak.add_argument("--agents-per-process", type=_positive_int, default=1, metavar="K",
                      help="as run's; above 1 no single agent can be killed or frozen, so none is")
    soak.add_argument("--zenoh-router", metavar="ENDPOINT", help="as run's: with it, router restarts are drawn too")
    soak.add_argument("--no-progress", action="store_true")
    soak.add_argument("--no-plots", action="store_true")
    soak.set_defaults(func=cmd_soak)

    add_view_parser(sub)

    check = sub.add_parser("check", help="validate a scenario and list every warning")
    check.add_argument("config")
    check.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    check.set_defaults(func=cmd_check)

    design = sub.add_parser("design", help="propose parameters from aircraft limits")
    design.add_argument(
        "--aircraft", action="append", required=True, metavar="SPEC",
        help="NAME:speed=V,bank=DEG[,desired=VD][,efficiency=ETA] (m/s, degrees; ETA: the turn rate at a bank "
             "over g tan(bank)/V, 1 by default); repeat for each aircraft type",
    )
    design.add_argument("--range", type=float, help="communication range R in m (default: the smallest that works)")
    design.add_argument("--safe-distance", type=float, required=True, help="minimum separation r in m")
    design.add_argument("--heading-gain-fraction", type=float, default=0.2,
                        help="share of the turn-rate limit given to the heading gain k (default 0.2)")
    design.add_argument("--heading-law", choices=HEADING_LAWS, default="eq15",
                        help="the heading law the parameters are for ([scenario] heading_law; default eq15, the "
                             "paper's; standoff: docs/controller.md section 12)")
    design.add_argument("--wind", type=float, default=0.0, metavar="M_S",
                        help="design for a steady wind of this speed (docs/controller.md, \"In wind\"; default 0)")
    design.add_argument("--control-rate", type=float, metavar="HZ",
                        help="report the margins (docs/controller.md §10) of an agent at this rate; without --range, "
                             "the range is the smallest that leaves them a band")
    design.add_argument("--turn-response", type=float, default=0.58, metavar="S",
                        help="with --control-rate: the autopilot's roll dead time plus lag (default 0.58, ArduPlane's)")
    design.add_argument("--peer-age", type=float, default=0.5, metavar="S",
                        help="with --control-rate: the oldest peer state used (default 0.5, [agent] peer_stale_after_s)")
    design.add_argument("--toml", help="write the vehicle types and swarm tables to this file")
    design.add_argument("--json", action="store_true", help="also print the design as JSON")
    design.set_defaults(func=cmd_design)
    return parser


def main(argv: list[str] | None = None) -> int:
    return run_subcommand(build_parser(), argv)


if __name__ == "__main__":
    sys.exit(main())
