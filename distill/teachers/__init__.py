"""teachers: label sources, the teachers that label (L1, R1, L2, R2) with D1, F1, D2 and the KITTI GT import.
Imports the layers below it (student, metrics, kitti, labels), never generate, training or the CLI."""

from distill.teachers.base import FileSource, LabelSource, Teacher, TeacherInfo
from distill.teachers.registry import TEACHERS, get_teacher, list_teachers

__all__ = ["TEACHERS", "FileSource", "LabelSource", "Teacher", "TeacherInfo", "get_teacher", "list_teachers"]
