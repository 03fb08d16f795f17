"""Run the README's Python example (the first ```python block) as it stands, in the current folder."""

import re
import sys
from pathlib import Path

text = Path(sys.argv[1]).read_text()
blocks = re.findall(r"```python\n(.*?)```", text, re.S)
if not blocks:
    sys.exit("readme_example: README.md has no ```python block")
exec(compile(blocks[0], "README.md (python example)", "exec"), {"__name__": "__main__"})
print("readme_example: the README's Python example runs")
