"""teachers: adapters that label (L1, R1, L2, R2) with D1, F1, D2. Imports manifests only."""

from teachers.base import Teacher, TeacherInfo
from teachers.registry import TEACHERS, get_teacher, list_teachers

__all__ = ["TEACHERS", "Teacher", "TeacherInfo", "get_teacher", "list_teachers"]
