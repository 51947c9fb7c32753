"""The twin learns its machine: identification, online estimation, adaptive control.
"""
