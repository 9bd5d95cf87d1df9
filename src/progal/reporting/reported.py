"""The paper's reported numbers, as data: every cell this artifact reproduces or audits.

Transcribed by hand from the paper's LaTeX source (main text and supplement). Each entry
names the table label (or, for a table without a label, what it is), the row and column as
printed, the value, the printed string (so the precision is known), the unit and the line of
the LaTeX source it came from, so a reviewer can check the transcription line by line. Only
numbers are stored here, never the paper's text.

Every entry is a *reported* number (``status == "reported"``): nothing in this module is a
result of this replication.

Figures whose source holds no numbers (``fig:success_LI``, ``fig:risk_coverage``,
``fig:libero_robustness``: their images are not part of the source) are listed in
:data:`FIGURES_WITHOUT_NUMBERS`; nothing is read off them.
"""

from __future__ import annotations

from dataclasses import dataclass
from decimal import Decimal
from typing import Literal

Where = Literal["table", "caption", "text", "abstract"]


@dataclass(frozen=True)
class Reported:
    """One number as the paper prints it."""

    table: str  # LaTeX label of the table (for text entries: the table the number quotes)
    row: str
    column: str
    value: float
    printed: str  # the digits as printed (LaTeX ``{,}`` thousands separators removed)
    unit: str
    line: int  # line of the LaTeX source
    where: Where = "table"
    bold: bool = False  # printed in bold (the table's "best in column" mark)
    note: str = ""
    status: str = "reported"

    @property
    def half_unit(self) -> float:
        """Half a unit of the last printed digit: the rounding tolerance of this number.

        ``"4.6"`` -> 0.05, ``"0.81"`` -> 0.005, ``"2400"`` -> 0.5; a number written as a word
        (``"six"``) is exact (0).
        """
        try:
            exponent = Decimal(self.printed.replace(",", "")).as_tuple().exponent
        except ArithmeticError:
            return 0.0
        return 0.5 * 10.0 ** int(exponent)


def _table(
    table: str,
    columns: tuple[str, ...],
    unit: str | tuple[str, ...],
    rows: list[tuple[str, int, str, str]],
) -> list[Reported]:
    """Expand printed rows (name, line, "v1 v2 ...", bold columns "ij") into entries.

    ``bold`` lists the indices (as digits) of the columns printed in bold on that row.
    """
    units = (unit,) * len(columns) if isinstance(unit, str) else unit
    out: list[Reported] = []
    for name, line, values, bold in rows:
        cells = values.split()
        if len(cells) != len(columns):
            raise ValueError(f"{table} {name!r}: {len(cells)} values for {len(columns)} columns")
        for j, (column, printed) in enumerate(zip(columns, cells, strict=True)):
            out.append(
                Reported(
                    table,
                    name,
                    column,
                    float(printed),
                    printed,
                    units[j],
                    line,
                    bold=str(j) in bold,
                )
            )
    return out


# ---------------------------------------------------------------------------------------------
# Main text
# ---------------------------------------------------------------------------------------------

LIBERO_COLUMNS = ("Camera", "Robot", "Language", "Light", "Background", "Noise", "Layout")
LIBERO_TOTAL = "Total"
LIBERO = "tab:libero-robustness"
LIBERO_ROBUSTNESS = _table(
    LIBERO,
    (*LIBERO_COLUMNS, LIBERO_TOTAL),
    "% success",
    [
        ("OpenVLA", 381, "0.8 3.5 23.0 8.1 34.8 15.2 28.5 17.3", ""),
        ("OpenVLA-OFT", 382, "56.4 31.9 79.5 88.7 93.3 75.8 74.2 70.0", ""),
        ("OpenVLA-OFT_w", 383, "10.4 38.7 70.5 76.8 93.6 49.9 69.9 56.4", ""),
        ("NORA", 384, "2.2 37.0 65.1 45.7 58.6 12.8 62.1 39.8", ""),
        ("WorldVLA", 385, "0.1 27.9 41.6 43.7 17.1 10.9 38.0 25.3", ""),
        ("UniVLA", 386, "1.8 46.2 69.6 69.0 81.0 21.2 31.9 43.9", ""),
        ("pi_0", 387, "13.8 6.0 58.8 85.0 81.4 79.0 68.9 54.6", ""),
        ("pi_0-Fast", 388, "65.1 21.6 61.0 73.2 73.2 74.4 68.8 64.2", ""),
        ("RIPT-VLA", 389, "55.2 31.2 77.6 88.4 91.6 73.5 74.2 69.3", ""),
        ("OpenVLA-OFT_m", 390, "55.6 21.7 81.0 92.7 91.0 78.6 68.7 68.1", ""),
        ("OpenVLA-OFT+", 391, "92.8 30.3 85.8 94.9 93.9 89.3 77.6 79.6", "345"),
        ("ProGAL-VLA (Ours)", 392, "93.2 71.5 93.6 86.8 92.3 74.8 86.7 85.5", "01267"),
    ],
)

CAB_COLUMNS = ("AUROC", "AUPR", "ECE", "Cov@95", "FPR@95", "Clar@Ambig", "Unambig SR")
CAB_TOTAL = "Total"
CAB = "tab:cab-ambiguity"
#: Direction of each CAB column as the table's arrows print it (+1 higher is better).
CAB_DIRECTION = {c: (-1 if c in ("ECE", "FPR@95") else 1) for c in (*CAB_COLUMNS, CAB_TOTAL)}
CAB_AMBIGUITY = _table(
    CAB,
    (*CAB_COLUMNS, CAB_TOTAL),
    ("fraction", "fraction", "%", "fraction", "fraction", "fraction", "fraction", "fraction"),
    [
        ("OpenVLA", 423, "0.52 0.49 14.3 0.31 0.72 0.09 0.74 0.47", ""),
        ("ProGAL (w/o L_GAC)", 424, "0.66 0.63 9.8 0.57 0.41 0.42 0.82 0.64", ""),
        ("ProGAL (entropy-only)", 425, "0.73 0.70 7.1 0.63 0.33 0.58 0.84 0.69", ""),
        ("ProGAL-VLA (Ours)", 426, "0.81 0.79 4.6 0.78 0.18 0.81 0.89 0.79", "01234567"),
    ],
)

CORE = "core"  # the paper's label for the retrieval / language-ignorance table
RETRIEVAL_COLUMNS = ("N=8 R@1", "N=8 R@5", "N=16 R@1", "N=32 R@1")
LI_COLUMNS = ("LI Simple", "LI Spatial", "LI Relational")
RETRIEVAL_LI = _table(
    CORE,
    (*RETRIEVAL_COLUMNS, *LI_COLUMNS),
    ("recall",) * 4 + ("language ignorance",) * 3,
    [
        ("OpenVLA", 445, "0.41 0.72 0.28 0.15 0.36 0.49 0.57", ""),
        ("ProGAL (w/o L_GAC)", 447, "0.57 0.86 0.43 0.29 0.22 0.31 0.45", ""),
        ("ProGAL (L -> pi_fast)", 449, "0.50 0.83 0.35 0.24 0.27 0.33 0.42", ""),
        ("ProGAL (Ours)", 451, "0.71 0.93 0.58 0.41 0.08 0.14 0.19", "0123456"),
    ],
)

LATENCY = "tab:latency-singlecol"
LATENCY_COMPONENTS = ("Detector", "GSM", "SACA", "pi_fast")
LATENCY_TOTAL = "Total"
LATENCY_TABLE = [
    Reported(LATENCY, stat, col, float(p), p, "ms", line, bold=col == LATENCY_TOTAL)
    for col, line, mean, sd in [
        ("Detector", 466, "43.0", "26.4"),
        ("GSM", 467, "15.8", "9.7"),
        ("SACA", 468, "10.7", "6.6"),
        ("pi_fast", 469, "26.9", "16.5"),
        (LATENCY_TOTAL, 470, "96.4", "59.2"),
    ]
    for stat, p in (("mean", mean), ("sd", sd))
] + [
    Reported(LATENCY, "throughput", "FPS", 10.31, "10.31", "FPS", 460, "caption"),
    Reported(LATENCY, "episodes", "n", 100, "100", "episodes", 460, "caption"),
    # The results text's own total (section "Runtime and latency").
    Reported(LATENCY, "text mean", LATENCY_TOTAL, 107.5, "107.5", "ms", 496, "text"),
    Reported(LATENCY, "text sd", LATENCY_TOTAL, 66.0, "66.0", "ms", 496, "text"),
    Reported(LATENCY, "text throughput", "FPS", 9.31, "9.31", "FPS", 496, "text"),
]

CAB_STATS = "tab:cab-stats"
CAB_STATISTICS = [
    Reported(CAB_STATS, "Scenes", "train", 32, "32", "scenes", 323),
    Reported(CAB_STATS, "Scenes", "val", 8, "8", "scenes", 323),
    Reported(CAB_STATS, "Scenes", "test", 8, "8", "scenes", 323),
    Reported(CAB_STATS, "Objects per scene", "min", 3, "3", "objects", 324),
    Reported(CAB_STATS, "Objects per scene", "mean", 4.8, "4.8", "objects", 324),
    Reported(CAB_STATS, "Objects per scene", "max", 6, "6", "objects", 324),
    Reported(CAB_STATS, "Attributes", "colors", 4, "4", "values", 330),
    Reported(CAB_STATS, "Attributes", "color share", 25, "25", "% (approx.)", 330),
    Reported(CAB_STATS, "Attributes", "sizes", 2, "2", "values", 331),
    Reported(CAB_STATS, "Attributes", "size share", 50, "50", "% (approx.)", 331),
    Reported(CAB_STATS, "Instructions", "total", 2400, "2400", "instructions", 333),
    Reported(CAB_STATS, "Unambig / Ambig", "unambiguous", 1200, "1200", "instructions", 335),
    Reported(CAB_STATS, "Unambig / Ambig", "ambiguous", 1200, "1200", "instructions", 335),
    Reported(CAB_STATS, "Ambiguity rule", "min matching entities", 2, "2", "entities", 337),
]

# ---------------------------------------------------------------------------------------------
# Supplement
# ---------------------------------------------------------------------------------------------

BREAKDOWN = "tab:robustness_breakdown"
BREAKDOWN_COLUMNS = ("Joint Drift", "Joint Jitter", "Viewpoint Shift", "FOV Change")
#: Which column of tab:libero-robustness each breakdown column is a sub-dimension of (the
#: breakdown table's own header: "Robot Perturbation" | "Camera Perturbation").
BREAKDOWN_PARENT = {
    "Joint Drift": "Robot",
    "Joint Jitter": "Robot",
    "Viewpoint Shift": "Camera",
    "FOV Change": "Camera",
}
ROBUSTNESS_BREAKDOWN = _table(
    BREAKDOWN,
    BREAKDOWN_COLUMNS,
    "% success",
    [
        ("OpenVLA", 1174, "2.1 4.9 1.2 0.4", ""),
        ("OpenVLA-OFT+", 1175, "28.5 35.1 68.4 78.0", ""),
        ("ProGAL-VLA (Ours)", 1176, "68.2 74.8 85.1 91.7", "0123"),
    ],
)

FAILURE = "tab:failure_modes"
FAILURE_COLUMNS = ("Grounding Fail", "Grasp Fail", "Planning Fail", "Success Rate")
FAILURE_MODES = _table(
    FAILURE,
    FAILURE_COLUMNS,
    "% of episodes",
    [
        ("OpenVLA", 1216, "41.2 12.5 5.1 41.2", ""),
        ("ProGAL (w/o L_GAC)", 1217, "22.4 14.1 4.8 58.7", ""),
        ("ProGAL-VLA", 1218, "6.3 7.1 4.5 82.1", "0123"),
    ],
)

HYPER = "hyperparameter table (supplement, no label)"
HYPERPARAMETERS = [
    Reported(HYPER, "Graph Memory Size", "N_max", 16, "16", "entity nodes", 1115),
    Reported(HYPER, "Entity Embedding Dim.", "d", 1024, "1024", "dims", 1116),
    Reported(HYPER, "Semantic Input", "projection", 4096, "4096", "dims", 1121),
    Reported(HYPER, "Batch Size", "value", 128, "128", "samples", 1128),
    Reported(HYPER, "GAC Loss Weight", "lambda", 0.1, "0.1", "", 1129),
    Reported(HYPER, "Temperature", "tau", 0.07, "0.07", "", 1130),
]

# ---------------------------------------------------------------------------------------------
# Numbers quoted in the abstract and the text, each pointing at the cell it quotes
# ---------------------------------------------------------------------------------------------


def _q(table: str, row: str, column: str, printed: str, line: int, where: Where) -> Reported:
    return Reported(table, row, column, float(printed), printed, "", line, where)


OURS_LIBERO, OURS_CAB, OURS_CORE = "ProGAL-VLA (Ours)", "ProGAL-VLA (Ours)", "ProGAL (Ours)"
TEXT_QUOTES = [
    # abstract (line 39)
    _q(LIBERO, "OpenVLA-OFT+", "Robot", "30.3", 39, "abstract"),
    _q(LIBERO, OURS_LIBERO, "Robot", "71.5", 39, "abstract"),
    _q(CORE, "OpenVLA", "N=8 R@1", "0.41", 39, "abstract"),
    _q(CORE, OURS_CORE, "N=8 R@1", "0.71", 39, "abstract"),
    _q(CAB, OURS_CAB, "AUROC", "0.81", 39, "abstract"),
    _q(CAB, "OpenVLA", "AUROC", "0.52", 39, "abstract"),
    _q(CAB, OURS_CAB, "AUPR", "0.79", 39, "abstract"),
    _q(CAB, "OpenVLA", "Clar@Ambig", "0.09", 39, "abstract"),
    _q(CAB, OURS_CAB, "Clar@Ambig", "0.81", 39, "abstract"),
    # results, "Robustness on LIBERO-Plus" (line 481)
    _q(LIBERO, "OpenVLA", "Camera", "0.8", 481, "text"),
    _q(LIBERO, "OpenVLA-OFT+", "Robot", "30.3", 481, "text"),
    _q(LIBERO, OURS_LIBERO, "Robot", "71.5", 481, "text"),
    _q(LIBERO, "OpenVLA-OFT+", "Layout", "77.6", 481, "text"),
    _q(LIBERO, OURS_LIBERO, "Layout", "86.7", 481, "text"),
    _q(LIBERO, OURS_LIBERO, "Total", "85.5", 481, "text"),
    # results, "Ambiguity detection ... on CAB" (line 488)
    *[
        _q(CAB, row, col, p, 488, "text")
        for row, col, p in [
            ("OpenVLA", "AUROC", "0.52"),
            ("ProGAL (w/o L_GAC)", "AUROC", "0.66"),
            (OURS_CAB, "AUROC", "0.81"),
            ("OpenVLA", "AUPR", "0.49"),
            ("ProGAL (w/o L_GAC)", "AUPR", "0.63"),
            (OURS_CAB, "AUPR", "0.79"),
            ("OpenVLA", "ECE", "14.3"),
            (OURS_CAB, "ECE", "4.6"),
            ("OpenVLA", "Cov@95", "0.31"),
            (OURS_CAB, "Cov@95", "0.78"),
            ("OpenVLA", "FPR@95", "0.72"),
            (OURS_CAB, "FPR@95", "0.18"),
            ("OpenVLA", "Clar@Ambig", "0.09"),
            (OURS_CAB, "Clar@Ambig", "0.81"),
            ("OpenVLA", "Unambig SR", "0.74"),
            (OURS_CAB, "Unambig SR", "0.89"),
            ("OpenVLA", "Total", "0.47"),
            (OURS_CAB, "Total", "0.79"),
        ]
    ],
    # results, "Entity retrieval and language ignorance" (lines 491, 493)
    *[
        _q(CORE, row, col, p, 491, "text")
        for row, col, p in [
            ("OpenVLA", "N=8 R@1", "0.41"),
            (OURS_CORE, "N=8 R@1", "0.71"),
            ("OpenVLA", "N=16 R@1", "0.28"),
            (OURS_CORE, "N=16 R@1", "0.58"),
            ("OpenVLA", "N=32 R@1", "0.15"),
            (OURS_CORE, "N=32 R@1", "0.41"),
        ]
    ],
    *[
        _q(CORE, row, col, p, 493, "text")
        for row, values in [
            ("OpenVLA", ("0.36", "0.49", "0.57")),
            ("ProGAL (w/o L_GAC)", ("0.22", "0.31", "0.45")),
            ("ProGAL (L -> pi_fast)", ("0.27", "0.33", "0.42")),
            (OURS_CORE, ("0.08", "0.14", "0.19")),
        ]
        for col, p in zip(LI_COLUMNS, values, strict=True)
    ],
    # supplement, "Granular Robustness Analysis" (lines 1149-1162)
    _q(BREAKDOWN, "OpenVLA", "Joint Drift", "2.1", 1149, "text"),
    _q(BREAKDOWN, "ProGAL-VLA (Ours)", "Joint Drift", "68.2", 1149, "text"),
    _q(BREAKDOWN, "ProGAL-VLA (Ours)", "Joint Jitter", "74.8", 1152, "text"),
    _q(BREAKDOWN, "OpenVLA", "Viewpoint Shift", "1.2", 1159, "text"),
    _q(BREAKDOWN, "ProGAL-VLA (Ours)", "Viewpoint Shift", "85.1", 1159, "text"),
    _q(BREAKDOWN, "ProGAL-VLA (Ours)", "FOV Change", "91.7", 1162, "text"),
    # supplement, "Failure Mode Analysis" (lines 1190-1200)
    _q(FAILURE, "OpenVLA", "Grounding Fail", "41.2", 1190, "text"),
    _q(FAILURE, "ProGAL-VLA", "Grounding Fail", "6.3", 1191, "text"),
    _q(FAILURE, "ProGAL (w/o L_GAC)", "Grounding Fail", "22.4", 1200, "text"),
    _q(FAILURE, "ProGAL-VLA", "Grounding Fail", "6.3", 1200, "text"),
]

#: Claims in words rather than cells, as numbers (the audit checks them against the tables).
WORD_CLAIMS = [
    Reported(
        CORE,
        "OpenVLA / ProGAL (Ours)",
        "LI reduction factor (low)",
        3,
        "3",
        "x",
        39,
        "abstract",
        note="'reduces language ignorance by 3x-4x'",
    ),
    Reported(
        CORE,
        "OpenVLA / ProGAL (Ours)",
        "LI reduction factor (high)",
        4,
        "4",
        "x",
        39,
        "abstract",
        note="'reduces language ignorance by 3x-4x'",
    ),
    Reported(
        LIBERO,
        OURS_LIBERO,
        "columns with the best score",
        6,
        "six",
        "of 8 columns",
        481,
        "text",
        note="'attains the best score in six of eight columns'",
    ),
]

#: Figures the artifact redraws whose LaTeX source carries no numbers (images only).
FIGURES_WITHOUT_NUMBERS = {
    "fig:success_LI": "success and language-ignorance error for pi_fast on L, s_t, g_t (line 402)",
    "fig:risk_coverage": "risk-coverage curves on CAB (line 410)",
    "fig:libero_robustness": "per suite x dimension bars (supplement, line 1320)",
}

ALL: list[Reported] = [
    *LIBERO_ROBUSTNESS,
    *ROBUSTNESS_BREAKDOWN,
    *FAILURE_MODES,
    *CAB_STATISTICS,
    *CAB_AMBIGUITY,
    *RETRIEVAL_LI,
    *LATENCY_TABLE,
    *HYPERPARAMETERS,
    *TEXT_QUOTES,
    *WORD_CLAIMS,
]


def cells(table: str, where: Where = "table") -> list[Reported]:
    """Every entry of ``table`` printed in the given place (default: the table body)."""
    return [r for r in ALL if r.table == table and r.where == where]


def cell(table: str, row: str, column: str, where: Where = "table") -> Reported:
    """The one entry at (table, row, column); KeyError if absent or ambiguous."""
    found = [r for r in ALL if (r.table, r.row, r.column, r.where) == (table, row, column, where)]
    if len(found) != 1:
        raise KeyError(f"{len(found)} entries for {(table, row, column, where)}")
    return found[0]


def value(table: str, row: str, column: str) -> float:
    """The table-body value at (table, row, column)."""
    return cell(table, row, column).value


def rows(table: str) -> list[str]:
    """The table's row names, in printed order."""
    return list(dict.fromkeys(r.row for r in cells(table)))
