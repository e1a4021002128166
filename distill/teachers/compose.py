"""``compose``: a scene-flow label set with a chosen teacher per component (``d1=``, ``d2=``, ``flow=``).

    distill generate --teacher compose --teacher-option d1=flow-stereo --teacher-option flow=opencv-flow ...

Each component's values, validity, confidence and extras named ``*_<component>`` come unchanged from its
teacher's Labels (D2 is on the L1 grid through that teacher's own flow). Each component's teacher takes its options
as ``<component>.KEY=VALUE`` (``d1.config=stereo.toml``, ``flow.iters=12``, ``flow.weights=FILE``;
distill.teachers.nested). A teacher chosen for several components with the same options runs once. The manifest
records each component's teacher: ``teacher_version`` reads
``1[d1=NAME@VERSION,d2=NAME@VERSION,flow=NAME@VERSION]`` and the config hash digests each component's name,
version and config hash (which digests that teacher's options), so changing one component's teacher or one of its
options changes the run key.
"""

from __future__ import annotations

import json

import numpy as np

from distill.labels.errors import ConfigError
from distill.labels.schema import COMPONENTS, Labels
from distill.teachers.base import TeacherInfo, check_batch, config_digest, reads_files
from distill.teachers.nested import TeacherSpec
from distill.teachers.registry import build_inner


class ComposeTeacher:
    """D1, D2 and F1 each from its own teacher; ``predict`` takes N×H×W×3 uint8 RGB batches, returns N Labels."""

    name = "compose"
    version = "1"
    components = COMPONENTS
    nested_teachers = COMPONENTS

    def __init__(self, d1: str | TeacherSpec = "opencv", d2: str | TeacherSpec = "opencv",
                 flow: str | TeacherSpec = "opencv", device: str = "cpu") -> None:
        specs = {c: v if isinstance(v, TeacherSpec) else TeacherSpec(str(v), {}, c)
                 for c, v in zip(COMPONENTS, (d1, d2, flow), strict=True)}
        self.choice = {c: s.name for c, s in specs.items()}
        # one instance per (name, options): components that share both share one run
        self.key = {c: json.dumps([s.name, dict(s.options)], sort_keys=True, default=str) for c, s in specs.items()}
        self.teachers = {}
        for c, spec in specs.items():
            if self.key[c] in self.teachers:
                continue
            teacher = build_inner(spec, device, c)
            if reads_files(teacher):
                raise ConfigError(f"--teacher-option {spec.option}={spec.name}: {spec.name} reads files; compose "
                                  "takes teachers that predict")
            self.teachers[self.key[c]] = teacher
        for c, spec in specs.items():
            if c not in self.teachers[self.key[c]].components:
                raise ConfigError(f"--teacher-option {spec.option}={spec.name}: teacher {spec.name} does not label {c}")

    def _info(self, c: str) -> TeacherInfo:
        return self.teachers[self.key[c]].info()

    def info(self) -> TeacherInfo:
        infos = [self._info(c) for c in COMPONENTS]
        version = f"{self.version}[" + ",".join(f"{c}={i.name}@{i.version}" for c, i in zip(COMPONENTS, infos,
                                                                                             strict=True)) + "]"
        shas = {c: i.weights_sha256 for c, i in zip(COMPONENTS, infos, strict=True) if i.weights_sha256}
        return TeacherInfo(self.name, version, self.components, ("valid", "confidence"),
                           sum(t.info().parameters for t in self.teachers.values()),
                           all(i.weights_loaded for i in infos), all(i.weights_available for i in infos),
                           config_digest(shas) if shas else None, infos[0].device)

    def config_hash(self) -> str:
        return config_digest({c: [self._info(c).name, self._info(c).version, self.teachers[k].config_hash()]
                              for c, k in self.key.items()})

    def to(self, device: str) -> ComposeTeacher:
        for t in self.teachers.values():
            t.to(device)
        return self

    def predict(self, l1: np.ndarray, r1: np.ndarray, l2: np.ndarray, r2: np.ndarray) -> list[Labels]:
        """Label a batch: each input N×H×W×3 uint8 RGB; N Labels of d1, d2, flow from their chosen teachers."""
        n, _, _ = check_batch(l1, r1, l2, r2)
        got = {key: t.predict(l1, r1, l2, r2) for key, t in self.teachers.items()}
        return [self._pick({c: got[key][i] for c, key in self.key.items()}) for i in range(n)]

    def _pick(self, by: dict[str, Labels]) -> Labels:
        kw = {c: by[c].get(c) for c in COMPONENTS}
        conf = {c: by[c].confidence[c] for c in COMPONENTS if c in by[c].confidence}
        extras = {k: v for c in COMPONENTS for k, v in by[c].extras.items() if k.endswith(f"_{c}")}
        return Labels(**kw, valid={c: by[c].valid[c] for c in COMPONENTS}, confidence=conf,
                      extras=extras).validate(self.name)
