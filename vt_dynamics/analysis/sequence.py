"""
Exact message-loss accounting from DDS publication sequence numbers (no ROS imports).

Every DDS writer numbers its samples 1, 2, 3, ...; a reader that sees 7 after 5 has missed
exactly one sample of that writer. rclpy 7.1 hands the number to a subscription
(``publication_sequence_number`` of the message info) but not the writer's GID, so the writers
of one topic are told apart by their numbering: a number continues the stream whose last
number is the closest below it, and a number below every stream's last one starts a new
stream (a new or restarted publisher counts from 1). With one publisher per topic, the usual
case, this is exact; several publishers whose numbers run within a few samples of each other
may be mixed up (the total is still a lower bound of the loss).

What cannot be seen from sequence numbers: samples lost after the last one received (a
writer that stops, or dies, after the loss), until the writer publishes again.
"""

#: Streams remembered per topic; the least recently continued one is forgotten beyond this.
MAX_STREAMS = 8


class SequenceLossCounter:
    """
    Count received and lost samples of one topic from their publication sequence numbers.

    Attributes
    ----------
    received : int
        Samples seen.
    lost : int
        Samples missing between consecutive numbers of a stream (summed over the streams).
    loss_events : int
        How many times a number skipped ahead (one event may lose many samples).
    streams_started : int
        Writers seen (a restarted publisher is a new writer).
    missed_at_start : int
        Numbers below the first one received from each writer (sum over writers): samples
        published before this subscription matched (a late joiner), or lost before the
        first one arrived. Kept apart from ``lost`` because the two cannot be told apart.
    duplicates : int
        Numbers seen twice in one stream (never expected from DDS; counted, not lost).

    """

    def __init__(self):
        self._last = []  # last number of each stream, most recently continued last
        self.received = 0
        self.lost = 0
        self.loss_events = 0
        self.streams_started = 0
        self.duplicates = 0
        self.missed_at_start = 0
        #: ``received`` just after the newest writer's first sample (0 before any sample):
        #: where in the taken samples a new (or restarted) writer began.
        self.new_stream_at = 0

    def observe(self, sequence_number):
        """
        Account one received sample.

        Parameters
        ----------
        sequence_number : int or None
            ``publication_sequence_number`` of the sample (>= 1). ``None`` (a middleware
            that does not report it) is counted as received, never as lost.

        Returns
        -------
        int
            Samples of this stream lost just before this one (0 if none).

        """
        self.received += 1
        if sequence_number is None:
            return 0
        last = self._last
        best = -1
        for index, previous in enumerate(last):
            if previous < sequence_number and (best < 0 or previous > last[best]):
                best = index
            elif previous == sequence_number:
                self.duplicates += 1
                return 0
        if best < 0:
            # A new writer; its numbering starts at 1.
            self.streams_started += 1
            self.new_stream_at = self.received
            self.missed_at_start += sequence_number - 1
            last.append(sequence_number)
            if len(last) > MAX_STREAMS:
                del last[0]
            return 0
        missing = sequence_number - last[best] - 1
        del last[best]
        last.append(sequence_number)
        if missing:
            self.lost += missing
            self.loss_events += 1
        return missing

    def as_dict(self):
        """Return the counters as ``{name: int}`` (for diagnostics and summaries)."""
        return {'received': self.received, 'lost': self.lost,
                'loss_events': self.loss_events, 'missed_at_start': self.missed_at_start,
                'publishers_seen': self.streams_started}
