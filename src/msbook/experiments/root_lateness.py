"""The crossover roots of a committed Monte Carlo run, and how late each comes against N*.

``msbook reproduce finite_n`` and ``msbook reproduce crossovers`` store, for each system and
each crossing pair (X, Y), the theory's crossover length
N*(X, Y) = (v_Y - v_X) / (B(X) - B(Y)) and the root of the Monte Carlo's mean paired
difference E[L(Ĝ^X_N) - L(Ĝ^Y_N)] with its standard error
(:func:`msbook.experiments.finite_n_checks.monte_carlo_crossover`). :func:`crossover_roots`
reads them into one :class:`CrossoverRoot` per system and pair, whose properties say how late
the Monte Carlo's root comes: in standard errors (:attr:`CrossoverRoot.z`) and relative to N*
(:attr:`CrossoverRoot.late_percent`).
"""

from __future__ import annotations

from typing import Any, NamedTuple

__all__ = ["CrossoverRoot", "crossover_roots"]


class CrossoverRoot(NamedTuple):
    """One crossing pair of one system: the theory's N*(X, Y) and the Monte Carlo's root.

    Parameters
    ----------
    system : str
        The system's label in the summary ("a = 0.5", "noisy sensor").
    pair : tuple of str
        (X, Y): X is the better predictor below the crossover, Y above it.
    theory : float
        N*(X, Y) of the closed forms.
    monte_carlo : float
        The root of the Monte Carlo's mean paired difference.
    standard_error : float
        The root's standard error (delta method).
    """

    system: str
    pair: tuple[str, str]
    theory: float
    monte_carlo: float
    standard_error: float

    @property
    def delay(self) -> float:
        """How much later than N* the Monte Carlo's root comes: root - N*."""
        return self.monte_carlo - self.theory

    @property
    def z(self) -> float:
        """How much later than N* the Monte Carlo's root comes, in its standard errors."""
        return self.delay / self.standard_error

    @property
    def ratio(self) -> float:
        """The Monte Carlo's root over N*."""
        return self.monte_carlo / self.theory

    @property
    def late_percent(self) -> float:
        """How much later than N* the Monte Carlo's root comes, in per cent of N*."""
        return 100 * (self.ratio - 1)

    @property
    def relative_error(self) -> float:
        """The root's standard error over the root: its precision."""
        return self.standard_error / self.monte_carlo

    @property
    def name(self) -> str:
        """The pair as the summaries and the plots write it, ``"X->Y"``."""
        return "->".join(self.pair)

    def __str__(self) -> str:
        """One line: N* of the theory, the Monte Carlo's root ± its SE, how late it comes."""
        return (
            f"{self.system}: N*({self.name}) = {self.theory:.0f} (theory), "
            f"{self.monte_carlo:.0f} ± {self.standard_error:.1f} (Monte Carlo), "
            f"{self.late_percent:+.1f} %, {self.z:+.1f} SE"
        )

    @property
    def slug(self) -> str:
        """System and pair as one identifier: ``"a0p5_SS_I"``, ``"noisy_sensor_I_MS"``."""
        system = self.system.replace("a = ", "a").replace(".", "p").replace(" ", "_")
        return "_".join((system, *self.pair))


def crossover_roots(summary: dict[str, Any]) -> dict[tuple[str, tuple[str, str]], CrossoverRoot]:
    """The crossover roots of a ``finite_n`` or a ``crossovers`` summary, by system and pair.

    Parameters
    ----------
    summary : dict
        A summary of ``msbook reproduce finite_n`` (its ``systems``, each with its
        ``crossovers``) or of ``msbook reproduce crossovers`` (its ``crossovers``, keyed by the
        value of a of the paper's misspecified system), as :func:`msbook.load_summary` returns
        it; each pair ``"X->Y"`` holds ``theory``, ``monte_carlo`` and ``standard_error``.

    Returns
    -------
    dict of (str, (str, str)) to CrossoverRoot
        Keyed by the system's label ("a = 0.5", "noisy sensor") and the pair (X, Y), in the
        summary's order.

    Examples
    --------
    The committed crossover run (the chapters run in the book's folder, where
    :func:`msbook.load_summary` needs no ``directory``): at a = 0.75 the Monte Carlo's
    N*(I, MS) comes a third later than the theory's.

    >>> from pathlib import Path
    >>> import msbook as ms
    >>> folder = Path(ms.__file__).parents[2] / "book" / "paper_scale"
    >>> roots = ms.crossover_roots(ms.load_summary("crossovers", directory=folder))
    >>> print(roots["a = 0.75", ("I", "MS")])
    a = 0.75: N*(I->MS) = 179 (theory), 242 ± 1.3 (Monte Carlo), +35.6 %, +49.1 SE

    A summary by hand:

    >>> summary = {"crossovers": {"0.5": {"SS->MS": {
    ...     "theory": 200.0, "monte_carlo": 230.0, "standard_error": 5.0}}}}
    >>> root = ms.crossover_roots(summary)["a = 0.5", ("SS", "MS")]
    >>> round(root.z, 6), round(root.late_percent, 6), root.name, root.slug
    (6.0, 15.0, 'SS->MS', 'a0p5_SS_MS')
    >>> print(root)
    a = 0.5: N*(SS->MS) = 200 (theory), 230 ± 5.0 (Monte Carlo), +15.0 %, +6.0 SE
    """
    if "systems" in summary:
        by_system = {label: entry["crossovers"] for label, entry in summary["systems"].items()}
    else:
        by_system = {f"a = {a}": pairs for a, pairs in summary["crossovers"].items()}
    return {
        (label, _pair(key)): _root(label, _pair(key), entry)
        for label, pairs in by_system.items()
        for key, entry in pairs.items()
    }


def _pair(key: str) -> tuple[str, str]:
    first, second = key.split("->")
    return first, second


def _root(label: str, pair: tuple[str, str], entry: dict[str, float]) -> CrossoverRoot:
    return CrossoverRoot(
        label,
        pair,
        float(entry["theory"]),
        float(entry["monte_carlo"]),
        float(entry["standard_error"]),
    )
