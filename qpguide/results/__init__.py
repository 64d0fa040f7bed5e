"""What a results folder holds, shared by the study runner (writer) and the report (reader).

- :mod:`.table` -- the metrics table: its columns and its CSV and Parquet forms.
"""
