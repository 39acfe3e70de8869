"""``ridejax create``: BCRET, its OPTIONS menu and data entry, or a TOML spec.

The session is the report's (TR 12413, BCRET and Appendix I): it opens at the OPTIONS
menu, ``STOP=-1; DATA ENTRY=0; ZERO PITCH=4; DATA CHECK=8 OR 9``, comes back to it after
each phase, and ends at -1.  The two files of ``BCRET, VEHIN, VEHLEV`` are the two
positional arguments: TAPE 8 (data entry writes it; zero pitch and data check 8 read
it) and TAPE 9 (zero pitch writes the leveled file; data check 9 reads it).

Answers from a terminal are checked one by one and a refused one is asked again.
Answers piped from a file cannot be asked again (the next line is meant for the next
question), so there the first refused answer stops the session with its reason, the
question and the line, and nothing is written: the files of a piped session are written
only when it ends at STOP (or at the end of the input, at the menu).

Menu numbers: "ZERO PITCH=4" is read as printed; "DATA CHECK=2 OR 9" in the OCR is 8 or
9 (the text: "selected by typing an 8 or 9 ... the tape number").
"""

from __future__ import annotations

import sys
from pathlib import Path

from ._shared import dialogue_stopped, guard

HELP = ("BCRET: the OPTIONS menu (data entry, zero pitch, data check) in engineering "
        "units, or --from SPEC.toml")

MENU = "OPTIONS: STOP=-1; DATA ENTRY=0; ZERO PITCH=4; DATA CHECK=8 OR 9"
OPTION_PROMPT = "OPTION ? "
OPTIONS = (-1, 0, 4, 8, 9)


def add_parser(sub):
    p = sub.add_parser(
        "create", help=HELP,
        description=HELP + ".  The session opens at BCRET's OPTIONS menu, as in the "
        "report's Appendix I: 0 asks the vehicle (lb, slug-ft^2, inches, lb/in, lb-s/in) "
        "and writes TAPE8; 4 levels TAPE8 into TAPE9; 8 or 9 data-checks that tape "
        "(3.8 s at 5 mph from the 1978 start); -1 stops.  Answer ? for help on a "
        "question.  From a terminal a refused answer is asked again; piped answers stop "
        "at the first refused one and write nothing.")
    p.add_argument("out", nargs="?", default="VEHIN.veh",
                   help="TAPE8, the vehicle file data entry writes (default VEHIN.veh, the "
                   "report's name)")
    p.add_argument("leveled", nargs="?", default="VEHLEV.veh",
                   help="TAPE9, the leveled file ZERO PITCH writes (default VEHLEV.veh)")
    p.add_argument("--from", dest="spec", metavar="SPEC.toml",
                   help="read the data from a TOML spec (units in the keys) and write TAPE8, "
                   "no menu; see ridejax/data/m151a1.toml")
    p.add_argument("--force", action="store_true",
                   help="replace existing files (never an input)")
    p.add_argument("--full-precision", action="store_true",
                   help="keep the digits of what was converted (in to ft, ...) instead of "
                   "rounding them to the digits BCRET printed: written with the spaced "
                   "writer, 9 columns and a blank before each 10-column field")
    return p


def input_echoing(prompt: str) -> str:
    """:func:`input`, echoing the answer when stdin is not a terminal (a readable log)."""
    line = input(prompt)
    if not sys.stdin.isatty():
        print(line)
    return line


def stdin_is_terminal() -> bool:
    try:
        return sys.stdin.isatty()
    except (AttributeError, ValueError):
        return False


class _Session:
    """What one BCRET session writes: at once from a terminal, at STOP when piped.

    A piped session that stops at a refused answer writes nothing, so its writes wait
    for the end; a person at a terminal sees each file written when its phase is done.
    ``vehicle(path)`` reads what the session has written there (or will write), else
    the file on disk.
    """

    def __init__(self, args, *, deferred: bool):
        self.args = args
        self.deferred = deferred
        self.pending: list[tuple[str, object]] = []
        self.texts: dict[Path, str] = {}  # vehicle files of this session, by path

    def may_write(self, path: Path, field: str) -> None:
        """Refuse (InputError) an output that exists, unless --force or ours already."""
        from .._io import check_outputs

        if path in self.texts:
            return
        check_outputs({field: path}, force=bool(self.args.force), stdin=True)

    def write_vehicle(self, path: Path, text: str, what: str) -> None:
        from .._io import atomic_write_text

        self.texts[path] = text
        if self.deferred:
            self.pending.append((f"{what} WRITTEN: {path}",
                                 lambda: atomic_write_text(path, self.texts[path])))
            print(f"{what} READY FOR {path} (written at STOP)")
        else:
            atomic_write_text(path, text)
            print(f"{what} WRITTEN: {path}")

    def later(self, message: str, action) -> None:
        if self.deferred:
            self.pending.append((message, action))
        else:
            action()
            print(message)

    def vehicle(self, path: Path):
        from ..vehicle_cards import parse_vehicle, read_vehicle

        if path in self.texts:
            return parse_vehicle(self.texts[path], file=str(path))
        return read_vehicle(path)

    def has(self, path: Path) -> bool:
        return path in self.texts or path.is_file()

    def commit(self) -> None:
        for message, action in self.pending:
            action()
            print(message)
        self.pending = []


def _option(text: str) -> int:
    from ..bcret import Reject

    t = text.strip().lower()
    if t == "stop":
        return -1
    try:
        v = float(t)
    except ValueError:
        v = None
    if v is None or v != int(v) or int(v) not in OPTIONS:
        hint = ""
        if v is None and t:
            # Answer files of ridejax before the menu began with the vehicle name.
            hint = (" (a vehicle name? choose DATA ENTRY, 0, first: an answer file made "
                    "for ridejax create without the menu needs a line 0 before the name "
                    "and a line -1 at the end)")
        raise Reject("answer -1 (stop), 0 (data entry), 4 (zero pitch), 8 (data check of "
                      "TAPE8) or 9 (data check of TAPE9)" + hint)
    return int(v)


def _menu_session(args, out: Path, leveled: Path) -> int:
    from ..bcret import AnswerRefused, Asker, DataRefused, DialogueEnded, Reject
    from ..errors import InputError, SimulationError

    deferred = not stdin_is_terminal()
    session = _Session(args, deferred=deferred)
    a = Asker(input_echoing, print, strict=deferred)
    tapes = {8: out, 9: leveled}
    print("BCRET (TR 12413).  ANSWER ? FOR HELP.")
    try:
        while True:
            print(MENU)

            def parse(text):
                opt = _option(text)
                try:
                    if opt == 0:
                        session.may_write(out, "TAPE8")
                    elif opt == 4:
                        if not session.has(out):
                            raise Reject(f"no vehicle data on TAPE8 ({out}): DATA ENTRY (0) "
                                         "first, or give an existing file as the first name")
                        session.may_write(leveled, "TAPE9")
                    elif opt in (8, 9) and not session.has(tapes[opt]):
                        raise Reject(f"no vehicle file on TAPE{opt} ({tapes[opt]}) to check"
                                     + (": ZERO PITCH (4) writes it" if opt == 9 else ""))
                except InputError as e:
                    raise Reject(str(e)) from None
                return opt

            try:
                opt = a.ask(OPTION_PROMPT, parse, MENU)
            except DialogueEnded:
                print()
                print("(input ended at the OPTIONS menu: taken as STOP)")
                opt = -1
            if opt == -1:
                session.commit()
                print("STOP")
                return 0
            try:
                if opt == 0:
                    _data_entry(args, a, session, out)
                elif opt == 4:
                    _zero_pitch(a, session, out, leveled)
                else:
                    _data_check(args, session, tapes[opt], opt)
            except (InputError, SimulationError) as e:
                # A phase that cannot finish (a travel on a flat part of the spring, a
                # vehicle that fails validation): said, then the menu again.
                if deferred:
                    raise
                print(f"  ** {e}")
    except DialogueEnded as e:
        return dialogue_stopped("ridejax create", e, "no file written")
    except AnswerRefused as e:
        return dialogue_stopped("ridejax create", e, "nothing written")
    except DataRefused as e:
        print()
        print(f"ridejax create: the vehicle entered fails the physical check: {e.reason} "
              f"(set by the answer to {e.question!r}); nothing written", file=sys.stderr)
        return 2
    except (InputError, SimulationError) as e:
        print()
        print(f"ridejax create: {e}; nothing written", file=sys.stderr)
        return 2


def _validator(full_precision: bool):
    """The physical validation of the vehicle as it will be written."""
    from ..bcret import classic_round
    from ._shared import check_vehicle

    def validate(vehicle):
        check_vehicle(vehicle if full_precision else classic_round(vehicle), None)

    return validate


def _card_text(vehicle, full_precision: bool) -> str:
    from ..bcret import classic_round
    from ..vehicle_writer import format_vehicle

    if full_precision:
        # Every digit of a 10-column field runs into the next (3.666666673.33333333):
        # the spaced writer keeps a blank before each field, 8 significant digits.
        return format_vehicle(vehicle, spaced=True)
    return format_vehicle(classic_round(vehicle))


def _data_entry(args, a, session: _Session, out: Path) -> None:
    from ..bcret import run_dialogue

    vehicle = run_dialogue(a.input, print, strict=a.strict, asker=a,
                           validate=_validator(args.full_precision))
    session.write_vehicle(out, _card_text(vehicle, args.full_precision), "VEHICLE FILE")
    s = vehicle.summary()
    print(f"  {s['name']}: {s['wheels_per_side']} wheels per side, "
          f"{s['sprung_weight_lb']:g} + {s['unsprung_weight_lb']:g} lb")


def ask_travel(a, n: int) -> list[float]:
    """Static-to-jounce-stop travel of each wheel, inches, asked through ``a``."""
    return [a.number(f"STATIC TO JOUNCE STOP TRAVEL AT WHEEL {i + 1} (INCHES) ? ", "inches",
                     lambda v: None if v > 0 else "the travel must be > 0 in")
            for i in range(n)]


def _zero_pitch(a, session: _Session, out: Path, leveled: Path) -> None:
    from ..leveling import level_vehicle, static_state
    from ..units import INCH
    from ..vehicle_writer import format_vehicle
    from ._shared import check_vehicle

    vehicle = session.vehicle(out)
    check_vehicle(vehicle, str(out))
    before = static_state(vehicle)
    print(f"  {vehicle.name}: static pitch {before.pitch_rad:+.3e} rad; jounce travel now "
          + ", ".join(f"wheel {i + 1} {v / INCH:.3f} in"
                      for i, v in enumerate(before.jounce_travel_ft)))
    travel = ask_travel(a, vehicle.n_wheels)
    lev = level_vehicle(vehicle, [t * INCH for t in travel])
    session.write_vehicle(leveled, format_vehicle(lev, spaced=True), "LEVELED VEHICLE FILE")


def _data_check(args, session: _Session, path: Path, tape: int) -> None:
    from .. import plotting
    from ..datacheck import data_check
    from ._shared import check_vehicle

    vehicle = session.vehicle(path)
    check_vehicle(vehicle, str(path))
    res = data_check(vehicle, start="1978")
    verdict = res.verdict()
    print(verdict)
    plot = Path(f"{path.stem}_check.png")
    try:
        session.may_write(plot, "plot")
    except Exception as e:  # an existing plot: the verdict is still worth having
        print(f"  (no plot: {e})")
        return
    session.later(f"PLOT WRITTEN: {plot}", lambda: plotting.plot_data_check(
        res.t, res.pitch_rad, res.z_ft, title=f"{vehicle.name} (TAPE{tape})",
        verdict=verdict, path=plot))


def run(args) -> int:
    from .._io import (
        atomic_write_text,
        check_outputs,
        refuse_overwrite,
        same_file,
        stdin_file,
    )
    from ..bcret import read_spec
    from ..errors import InputError
    from ..vehicle_cards import parse_vehicle
    from ._shared import check_vehicle

    out = Path(args.out)
    leveled = Path(args.leveled)
    if args.spec:
        # Refuse before reading anything, so no one waits for nothing.
        guard(args, {"out": out}, [args.spec])
        vehicle = read_spec(args.spec)
        text = _card_text(vehicle, args.full_precision)
        # Validated as written (rounded), before anything is written.
        check_vehicle(parse_vehicle(text, file=str(out)), args.spec)
        atomic_write_text(out, text)
        s = vehicle.summary()
        print(f"VEHICLE FILE WRITTEN: {out}  ({s['name']}: {s['wheels_per_side']} wheels "
              f"per side, {s['sprung_weight_lb']:g} + {s['unsprung_weight_lb']:g} lb)")
        return 0
    # The tapes' names are checked before the first question (distinct, not the answer
    # file, an existing folder); an existing file is refused only when a phase is about
    # to write it, since 4, 8 and 9 may read an existing TAPE8.
    if same_file(out, leveled):
        raise InputError("a TAPE9 file different from TAPE8", file=str(leveled),
                         field="TAPE9")
    check_outputs({k: p for k, p in (("TAPE8", out), ("TAPE9", leveled)) if not p.exists()},
                  force=True, stdin=True)
    answers = stdin_file()
    for field, path in (("TAPE8", out), ("TAPE9", leveled)):
        # An existing tape may be read (4, 8, 9), but never be the answer file itself.
        refuse_overwrite(path, answers, field=field)
    return _menu_session(args, out, leveled)
