"""``ridejax analyze``: BANALYZE, any signal of a run record, by name."""

from __future__ import annotations


from ._shared import add_force, dialogue_stopped, guard

HELP = "post-process a run record (BANALYZE): signals by name, statistics, PSD, histogram, plots"


def add_parser(sub):
    p = sub.add_parser(
        "analyze", help=HELP,
        description=HELP + ".  Without --signal, --other or --list it runs the interactive "
        "menu (piped answers stop at the first refused one).  Every table asked for goes "
        "to the PRINT file, once per signal; a plot puts only its heading there.")
    p.add_argument("record", help="record file written by `ridejax ride --out RUN.npz`")
    p.add_argument("--signal", help='signal name, e.g. "wheel 1 spring deflection", "cg '
                   'vertical acceleration", "point 44,0 vertical displacement", "item 9"')
    p.add_argument("--other", metavar="EXPR",
                   help='OTHER: up to three record items with scale factors, e.g. '
                   '"12*item9 - 12*item3" (needs --label and --units)')
    p.add_argument("--label", help="label of the OTHER signal")
    p.add_argument("--units", help="units of the OTHER signal (you answer for them)")
    p.add_argument("--inches", action="store_true", help="lengths in inches (default ft)")
    p.add_argument("--about-static", action="store_true",
                   help="a displacement about its static value (default: absolute, from the "
                   "model's zero; the statistics say which and give the static value)")
    p.add_argument("--stats", action="store_true", help="n, min, max, mean, RMS")
    p.add_argument("--psd", action="store_true",
                   help="PSD table (into the PRINT file only, as in 1978)")
    p.add_argument("--psd-plot", metavar="PNG", help="PSD plot")
    p.add_argument("--fmax", type=float, default=25.0,
                   help="highest frequency of PSD tables and plots, Hz (default 25)")
    p.add_argument("--hist", action="store_true", help="histogram table")
    p.add_argument("--hist-plot", metavar="PNG", help="histogram plot")
    p.add_argument("--bins", type=int, default=20, help="histogram bins (default 20)")
    p.add_argument("--plot", metavar="PNG", help="time plot of the signal")
    p.add_argument("--absorbed-power", action="store_true",
                   help="absorbed power, W (vertical accelerations in ft/s^2 only)")
    p.add_argument("--csv", metavar="CSV", help="write the signal against time as CSV")
    p.add_argument("--print", dest="print_file", default="PRINT.txt", metavar="FILE",
                   help="the PRINT report file (default PRINT.txt); an existing one is "
                   "appended to, as the 1978 program did, never replaced")
    p.add_argument("--list", action="store_true", help="list the record items (Table 1)")
    add_force(p, "plot and CSV files")
    return p


def run(args) -> int:
    from .. import plotting
    from ..analyze import (
        PrintReport,
        RunRecord,
        absorbed_power,
        hist_lines,
        hist_summary,
        histogram,
        other_signal,
        parse_other,
        power_lines,
        psd_lines,
        psd_summary,
        psd_table,
        run_menu,
        signal,
        stats_lines,
        write_csv,
    )
    from ..bcret import AnswerRefused, DialogueEnded
    from ..errors import InputError
    from ._shared import number
    from .create import input_echoing, stdin_is_terminal

    number(args.fmax, "--fmax", "a highest frequency (Hz)")
    number(args.bins, "--bins", "a number of histogram bins", low=1, low_ok=True,
           high=100_000, integer=True)

    menu = args.signal is None and args.other is None and not args.list
    outputs = {} if args.list else {
        "--print": args.print_file, "--csv": args.csv, "--plot": args.plot,
        "--psd-plot": args.psd_plot, "--hist-plot": args.hist_plot}
    guard(args, outputs, [args.record], append=("--print",), stdin=menu)
    rec = RunRecord.load(args.record)
    if args.list:
        for line in rec.identification():
            print(line)
        for k in range(1, rec.n_items + 1):
            desc, units = rec.item_name(k)
            print(f"ITEM {k:3d}  {desc} ({units})")
        return 0
    if args.signal is None and args.other is None:
        report = PrintReport(rec, args.print_file)
        report.write()
        try:
            run_menu(rec, report, input_echoing, print, fmax=args.fmax,
                     check_output=lambda f: guard(args, {"file": f},
                                                  [args.record, args.print_file]),
                     strict=not stdin_is_terminal())
        except (AnswerRefused, DialogueEnded) as e:
            return dialogue_stopped("ridejax analyze", e,
                                    f"PRINT file {report.path} holds the session so far")
        return 0
    if args.signal is not None and args.other is not None:
        raise InputError("either --signal or --other, not both", field="--other")
    if args.other is not None:
        if not args.label or not args.units:
            raise InputError("--label and --units with --other", field="--other")
        sig = other_signal(rec, parse_other(args.other), args.label, args.units,
                           about_static=args.about_static)
    else:
        sig = signal(rec, args.signal, inches=args.inches, about_static=args.about_static)
    if args.absorbed_power:
        absorbed_power(sig, rec.dt)  # refuse before anything is written
    if not (args.fmax > 0):
        raise InputError("a positive frequency (Hz)", field="--fmax", value=args.fmax)
    histogram(sig, args.bins)  # checks --bins
    actions = (args.stats, args.psd, args.psd_plot, args.hist, args.hist_plot, args.plot,
               args.absorbed_power, args.csv)
    stats = args.stats or not any(actions)
    report = PrintReport(rec, args.print_file)
    report.section(sig)
    print(f"SIGNAL {sig.heading} = {sig.definition}")
    if stats:
        lines = stats_lines(sig)
        print("\n".join(lines))
        report.add(lines)
    if args.psd:
        lines = psd_lines(sig, rec.dt, args.fmax)
        report.add(lines)
        print("\n".join(lines[:6]))
        print(f"  (PSD table in {report.path})")
    elif args.psd_plot:  # a plot only: PRINT gets the PSD's heading, not its table
        lines = psd_summary(sig, rec.dt, args.fmax)
        report.add([*lines, f"  PSD PLOT: {args.psd_plot}"])
        print("\n".join(lines))
    if args.psd_plot:
        f, s, df = psd_table(sig, rec.dt)
        plotting.plot_signal_psd(f, s, df=df, label=sig.label, units=sig.units,
                                 title=rec.title(), path=args.psd_plot, fmax=args.fmax)
        print(f"PSD plot: {args.psd_plot}")
    if args.hist:
        lines = hist_lines(sig, args.bins)
        report.add(lines)
        print("\n".join(lines))
    elif args.hist_plot:
        report.add([*hist_summary(sig, args.bins), f"  HISTOGRAM PLOT: {args.hist_plot}"])
    if args.hist_plot:
        edges, counts = histogram(sig, args.bins)
        plotting.plot_signal_histogram(edges, counts, label=sig.label, units=sig.units,
                                       title=rec.title(), path=args.hist_plot)
        print(f"histogram plot: {args.hist_plot}")
    if args.plot:
        plotting.plot_signal(rec.t, sig.values, label=sig.label, units=sig.units,
                             title=rec.title(), path=args.plot)
        print(f"time plot: {args.plot}")
    if args.absorbed_power:
        lines = power_lines(sig, rec.dt)
        report.add(lines)
        print("\n".join(lines))
    if args.csv:
        write_csv(rec, sig, args.csv)
        print(f"CSV: {args.csv}")
    print(f"PRINT file: {report.path}")
    return 0
