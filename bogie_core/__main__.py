"""Print the interface tables: ``python -m bogie_core``."""
from bogie_core.contracts import interface_table_markdown

print(interface_table_markdown())
