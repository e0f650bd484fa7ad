"""The dissertation's experimental protocols and the ``jaql bench`` commands (chapter 7)."""
